"""Cost of one controller update (IT2 fuzzy PD per reducer, T1 fuzzy PD, PID), one arbiter
evaluation and one full control cycle (mission, five behaviours, arbiter, fusion) on fed inputs.

    .venv/bin/python bench/bench_controllers.py

The measurements live in :mod:`rovapp.bench.controllers` (also run by ``rovapp bench``).
"""

from __future__ import annotations

from rovapp.bench.controllers import controller_figures


def main() -> None:
    result = controller_figures()
    for name, us in result["update_us"].items():
        print(f"{name} update: {us:.2f} us")
    print(f"arbiter evaluate: {result['arbiter_evaluate_us']:.1f} us")
    print(f"control cycle (mission + 5 behaviours + arbiter): {result['control_cycle_us']:.0f} us")


if __name__ == "__main__":
    main()
