#!/usr/bin/env bash
# A *pilot* of the fair comparison: the shipped specs at a tiny size (2 trials on 1 training
# seed and 1 direction; evaluation on 2 fresh seeds x 2 noise levels x 1 direction), to check
# the pipeline end to end and measure the cost of a run. Its numbers say nothing about the
# controllers. Outputs go to bench/fair/out/pilot/ (not the real run's directories).
#   nice -n 10 bash bench/fair/pilot.sh [--jobs N | --cluster ADDRESS]
set -euo pipefail
cd "$(dirname "$0")"
ROVAPP=${ROVAPP:-rovapp}
for kind in it2 t1 pid; do
  $ROVAPP tune "tune-$kind.toml" --out "out/pilot/tune-$kind" --no-progress "$@" \
    --spec-set tune.trials=2 --spec-set 'tune.seeds=[1000]' \
    --spec-set 'axes.direction=["1-2-3-4"]'
done
arms='[{name = "it2-tuned", controller = "it2", config = ["out/pilot/tune-it2/best.toml"]},
       {name = "t1-tuned", controller = "t1", config = ["out/pilot/tune-t1/best.toml"]},
       {name = "pid-tuned", controller = "pid", config = ["out/pilot/tune-pid/best.toml"]}]'
$ROVAPP sweep eval.toml --out out/pilot/eval --no-progress "$@" \
  --spec-set "arms=$(echo $arms)" --spec-set 'axes.seed=[5000, 5001]' \
  --spec-set 'axes.noise=[1.0, 6.0]' --spec-set 'axes.direction=["1-2-3-4"]'
$ROVAPP sweep report out/pilot/eval
