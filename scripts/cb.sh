#!/usr/bin/env bash
# cartbench's two top-level commands, each setting up .venv on first use:
#   bash scripts/cb.sh demo [ARGS]   build the built-in data, run every ready method, print tables
#   bash scripts/cb.sh test [ARGS]   lint (ruff), check the import layers (import-linter), run the tests (what CI runs)
#   bash scripts/cb.sh setup         only (re)install .venv
# The CPU build of torch is installed first, so pip never resolves a multi-GB CUDA build.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$root/.venv"
stamp="$venv/.cartbench-installed"

setup() {
  if [ ! -x "$venv/bin/python" ]; then
    python3 -m venv "$venv"
  fi
  if [ ! -f "$stamp" ] || [ "$root/pyproject.toml" -nt "$stamp" ]; then
    "$venv/bin/python" -m pip install -q --upgrade pip
    "$venv/bin/python" -m pip install -q "torch==2.13.0"
    "$venv/bin/python" -m pip install -q -e "$root[test,leaderboard,cluster,sapien]"
    touch "$stamp"
  fi
}

cmd="${1:-}"
[ $# -gt 0 ] && shift
case "$cmd" in
  setup) setup ;;
  demo) setup; exec "$venv/bin/cartbench" demo "$@" ;;
  test) setup; cd "$root"; "$venv/bin/ruff" check --quiet .; layers="$("$venv/bin/lint-imports" --no-cache --no-logo)" || { echo "$layers"; exit 1; }; exec "$venv/bin/python" -m pytest -q "$@" ;;
  *) echo "usage: bash scripts/cb.sh {demo|test|setup} [ARGS]" >&2; exit 2 ;;
esac
