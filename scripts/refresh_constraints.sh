#!/usr/bin/env bash
# Refresh constraints.txt: install affcli into a throw-away venv at the newest versions that
# pyproject.toml's bounds allow, run the whole test suite there, and only if it passes write the
# frozen set as the new constraints.txt (review the diff, then commit it).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3.11}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
"$PY" -m venv "$tmp/venv"
"$tmp/venv/bin/python" -m pip install -q --upgrade pip
"$tmp/venv/bin/python" -m pip install -q "torch==2.13.0"
"$tmp/venv/bin/python" -m pip install -q ".[test,ray]"
"$tmp/venv/bin/python" -m pytest -q -n 2 --dist loadfile
{
  echo "# The tested set of dependency versions: scripts/setup.sh installs with -c constraints.txt."
  echo "# Refresh: bash scripts/refresh_constraints.sh (fresh venv at the newest versions pyproject.toml allows, full test suite, then freeze)."
  "$tmp/venv/bin/python" -m pip freeze --exclude-editable | grep -v -i '^affcli\|^-e ' | sed 's/^\(torch==[0-9.]*\)+.*/\1/'
} > constraints.txt
echo "constraints.txt refreshed; review with git diff" >&2
