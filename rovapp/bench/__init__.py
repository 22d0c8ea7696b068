"""``rovapp bench``: one benchmark suite for the whole product (issue 9).

Each module measures one part and returns plain JSON-able dicts; :mod:`rovapp.bench.suite`
runs them in one process, one after another, so ratios compare figures taken in one run on
the same (shared, noisy) machine, and :mod:`rovapp.bench.report` prints them as text or
Markdown. The scripts under ``bench/`` are thin wrappers around these functions.
"""

from __future__ import annotations

__all__: list[str] = []
