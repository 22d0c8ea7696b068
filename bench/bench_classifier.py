"""Speed of the paper's five classifiers and of the type reducers (prints numbers; no assertions).

Run: .venv/bin/python bench/bench_classifier.py [--quick]
Targets (issue 4): 5-fold CV of FIT2-FELM (6 rules, 788 × 5) ≤ 50 ms; single-sample
prediction ≤ 30 µs; batch prediction ≥ 500k samples/s; sc vs km vs pyit2fls KM per sample.
The measurements live in :mod:`rovapp.bench.classifier` (also run by ``rovapp bench``).
"""

from __future__ import annotations

import argparse

from rovapp.bench.classifier import classifier_figures, reducer_figures


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small data, single repeats")
    args = parser.parse_args()
    result = classifier_figures(args.quick)
    if "skipped" in result:
        print(result["skipped"])
    else:
        print(f"data: {result['data']}")
        for name, f in result["models"].items():
            print(
                f"{name:11s} 5-fold CV {f['cv_5fold_ms']:8.1f} ms   single predict_proba "
                f"{f['predict_single_us']:7.1f} µs   batch "
                f"{f['predict_batch_samples_per_s'] / 1e3:7.0f}k samples/s"
            )
        f = result["models"]["fit2felm"]
        print(
            f"fit2felm on-board model file: single {f['onboard_predict_single_us']:.1f} µs "
            f"[target <= 30 µs], batch {f['onboard_predict_batch_samples_per_s'] / 1e3:.0f}k/s "
            "[target >= 500k/s]"
        )
    red = reducer_figures(args.quick)
    per = ", ".join(f"{k} {v:.2f} µs" for k, v in red["per_sample_us"].items())
    print(f"reducers, P={red['samples']}, M={red['rules']}, per sample: {per}")
    print("ratios: " + ", ".join(f"{k} = {v:.1f}x" for k, v in red["ratios"].items()))
    if "pyit2fls" in red:
        print(red["pyit2fls"])


if __name__ == "__main__":
    main()
