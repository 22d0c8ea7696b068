from __future__ import annotations

from collections.abc import Iterator

import pytest
from threadpoolctl import threadpool_limits


@pytest.fixture(autouse=True, scope="session")
def _one_blas_thread() -> Iterator[None]:
    # The matrices here are tiny: multi-threaded BLAS only adds contention on shared cores.
    with threadpool_limits(1):
        yield
