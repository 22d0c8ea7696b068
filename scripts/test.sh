#!/usr/bin/env bash
# Set everything up and run the whole test suite: lint, format, types, tests.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export PATH="$PWD/.venv/bin:$PATH"
# The real ArduSub SITL firmware, where it sits beside the checkout (CI has it): tests/sitl run
# against it; set ROVAPP_SITL to another launcher, or to "" to skip them.
if [ -z "${ROVAPP_SITL+set}" ] && [ -f ../shared/ardusub/run-sitl ]; then
  export ROVAPP_SITL="$PWD/../shared/ardusub/run-sitl"
fi

echo "== ruff check"; ruff check .
echo "== ruff format --check"; ruff format --check .
echo "== mypy --strict rovapp"; mypy --strict rovapp
echo "== systemd unit"; bash scripts/check-systemd.sh
echo "== pytest"
set +e
# --durations: every run says where its time went (the suite is to stay well inside CI's limit)
pytest -q --timeout=300 --durations=15 "$@"
status=$?
set -e
if [ "$status" -eq 5 ]; then
  echo "test.sh: pytest collected no tests: that is a failure" >&2
  exit 1
fi
exit "$status"
