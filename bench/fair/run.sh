#!/usr/bin/env bash
# The fair comparison (issue 17), whole: tune each controller with the same budget
# (bench/fair/tune-*.toml), evaluate the three tuned controllers on fresh seeds
# (bench/fair/eval.toml), then the report (bench/fair/out/eval/report.md, cells.csv, plots).
# Resumable: a rerun skips finished trials and cells.
#   nice -n 10 bash bench/fair/run.sh [--jobs N | --cluster ADDRESS]
set -euo pipefail
cd "$(dirname "$0")"
ROVAPP=${ROVAPP:-rovapp}
# Which code ran it. The workers import rovapp as the checkout holds it when each pool starts,
# so an edit under rovapp/ during the run would mix two codes in one table: refuse a dirty
# tree (FAIR_ALLOW_DIRTY=1 to go on anyway), and say at the end whether it stayed the same.
tree() { git -C ../.. rev-parse HEAD:rovapp 2>/dev/null || echo "not a git checkout"; }
dirty() { git -C ../.. status --porcelain -- rovapp 2>/dev/null; }
if [ -n "$(dirty)" ] && [ -z "${FAIR_ALLOW_DIRTY:-}" ]; then
  echo "run.sh: rovapp/ has uncommitted changes: commit them or run from a clone" >&2
  exit 2
fi
code=$(tree)
echo "run.sh: code: rovapp tree $code (commit $(git -C ../.. rev-parse --short HEAD 2>/dev/null))"
start=$(date +%s)
for kind in it2 t1 pid; do
  $ROVAPP tune "tune-$kind.toml" --no-progress "$@"
  echo "run.sh: tune-$kind done at +$(( $(date +%s) - start )) s"
done
$ROVAPP sweep eval.toml --no-progress "$@"
echo "run.sh: eval done at +$(( $(date +%s) - start )) s"
$ROVAPP sweep report out/eval
echo "run.sh: wall time $(( $(date +%s) - start )) s"
if [ "$(tree)" != "$code" ] || [ -n "$(dirty)" ]; then
  echo "run.sh: WARNING: rovapp/ changed during the run (tree $code, now $(tree)," \
    "local changes: $([ -n "$(dirty)" ] && echo yes || echo no)): the table may mix two codes" >&2
else
  echo "run.sh: the same code throughout: rovapp tree $code"
fi
