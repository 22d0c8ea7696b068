"""Start-up cost of the distributed engines rovapp sweep could use: Dask distributed and Ray.

For each engine, in a fresh interpreter per repetition: the import time, the time to start a
local cluster of two worker processes, and the first round trip of a trivial task (so the
workers are really up). The median of ``--repeat`` runs is printed. An engine that is not
installed in the interpreter is reported as such (pass ``--ray-python`` to time Ray from another
venv: it is not a rovapp dependency).

Run:

    nice -n 10 .venv/bin/python bench/sweep_engines.py [--repeat 3] [--ray-python PATH]

Install sizes (wheels with every dependency, for CPython 3.11) are measured without installing:

    pip download --only-binary=:all: --platform manylinux2014_aarch64 --python-version 3.11 \
        --implementation cp --abi cp311 -d DIR 'dask[distributed]'   # or ray; or x86_64
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys

DASK = """
import json, time
t0 = time.perf_counter()
from distributed import Client, LocalCluster
t1 = time.perf_counter()
if __name__ == "__main__":
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=":0", worker_dashboard_address=":0") as cluster:
        with Client(cluster) as client:
            t2 = time.perf_counter()
            assert client.submit(sum, [1, 2]).result() == 3
            t3 = time.perf_counter()
    print(json.dumps({"import_s": t1 - t0, "start_s": t2 - t1, "first_task_s": t3 - t2}))
"""

RAY = """
import json, time
t0 = time.perf_counter()
import ray
t1 = time.perf_counter()
ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
t2 = time.perf_counter()
@ray.remote
def add(a, b):
    return a + b
assert ray.get([add.remote(1, 2), add.remote(3, 4)]) == [3, 7]  # two worker processes
t3 = time.perf_counter()
ray.shutdown()
print(json.dumps({"import_s": t1 - t0, "start_s": t2 - t1, "first_task_s": t3 - t2}))
"""


def _measure(python: str, code: str, repeat: int) -> dict[str, float] | str:
    runs = []
    for _ in range(repeat):
        proc = subprocess.run(
            [python, "-c", code], capture_output=True, text=True, timeout=300, check=False
        )
        if proc.returncode != 0:
            last = (proc.stderr.strip().splitlines() or ["?"])[-1]
            return f"failed: {last}"
        runs.append(json.loads(proc.stdout.strip().splitlines()[-1]))
    return {k: round(statistics.median(r[k] for r in runs), 2) for k in runs[0]}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--ray-python", default=sys.executable, help="interpreter with ray")
    args = parser.parse_args()
    print(f"median of {args.repeat} fresh interpreters; local cluster of 2 worker processes")
    for name, python, code in (
        ("dask distributed", sys.executable, DASK),
        ("ray", args.ray_python, RAY),
    ):
        print(f"{name:17} {_measure(python, code, args.repeat)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
