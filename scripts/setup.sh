#!/usr/bin/env bash
# Create .venv (if needed) and install rovapp with its dev tools and the example plugin.
# Idempotent: re-installs only when pyproject.toml or the plugin's changed since the last run.
set -euo pipefail
cd "$(dirname "$0")/.."

PY=${PYTHON:-python3}
if ! "$PY" -c 'import sys; sys.exit(sys.version_info < (3, 11))' 2>/dev/null; then
  echo "setup: rovapp needs Python >= 3.11 (found: $("$PY" --version 2>&1)); set PYTHON=..." >&2
  exit 2
fi
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
stamp=.venv/.rovapp-installed
want=$(cat scripts/setup.sh pyproject.toml plugins/*/pyproject.toml 2>/dev/null | sha256sum | cut -d' ' -f1)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  .venv/bin/python -m pip install --quiet --upgrade pip
  # editable_mode=compat: a plain path in a .pth file, which mypy follows (setuptools' default
  # import-hook finder hides rovapp's types from `mypy --strict` run in a plugin's folder)
  .venv/bin/python -m pip install --quiet -e '.[dev]' --config-settings editable_mode=compat
  for plugin in plugins/*/; do
    if [ -f "$plugin/pyproject.toml" ]; then
      .venv/bin/python -m pip install --quiet --no-deps -e "$plugin" \
        --config-settings editable_mode=compat
    fi
  done
  echo "$want" > "$stamp"
fi
