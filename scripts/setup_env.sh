#!/usr/bin/env bash
# Create (or update) the project's environment in .venv/ at the repository root.
# torch and torchvision are the releases pip can install from this machine's local wheel store;
# everything else comes from the package registry. Re-running is fast when nothing changed.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3.11}
command -v "$PY" >/dev/null 2>&1 || PY=python3
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
stamp=.venv/.intentlab-installed
want=$(cat pyproject.toml scripts/setup_env.sh | sha256sum | cut -d' ' -f1)
if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
  # torch's wheel unpacks to about 6.5 GiB in .venv/; say so before pip fails half-way.
  read -r free_kib mount < <(df -Pk . | awk 'NR == 2 {print $4, $6}')
  if ! compgen -G ".venv/lib/python3*/site-packages/torch" >/dev/null && [ "${free_kib:-0}" -lt $((7 * 1024 * 1024)) ]; then
    echo "setup_env.sh: only $((free_kib / 1024)) MiB free on $mount;" \
         "the environment needs about 7 GiB (torch alone is 5.5 GiB). Free some space first." >&2
    exit 1
  fi
  .venv/bin/python -m pip install --quiet torch==2.14.1 torchvision==0.29.1
  .venv/bin/python -m pip install --quiet -e ".[test]"
  echo "$want" > "$stamp"
fi
