#!/usr/bin/env bash
# Set everything up and run the main job: the paper's tank mission in the built-in simulator.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
exec .venv/bin/rovapp demo "$@"
