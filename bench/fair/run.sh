#!/usr/bin/env bash
# The fair comparison (issue 17), whole: tune each controller with the same budget
# (bench/fair/tune-*.toml), evaluate the three tuned controllers on fresh seeds
# (bench/fair/eval.toml), then the report (bench/fair/out/eval/report.md, cells.csv, plots).
# Resumable: a rerun skips finished trials and cells.
#   nice -n 10 bash bench/fair/run.sh [--jobs N | --cluster ADDRESS]
set -euo pipefail
cd "$(dirname "$0")"
ROVAPP=${ROVAPP:-rovapp}
start=$(date +%s)
for kind in it2 t1 pid; do
  $ROVAPP tune "tune-$kind.toml" --no-progress "$@"
  echo "run.sh: tune-$kind done at +$(( $(date +%s) - start )) s"
done
$ROVAPP sweep eval.toml --no-progress "$@"
echo "run.sh: eval done at +$(( $(date +%s) - start )) s"
$ROVAPP sweep report out/eval
echo "run.sh: wall time $(( $(date +%s) - start )) s"
