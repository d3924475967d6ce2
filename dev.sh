#!/usr/bin/env bash
# One entry point for a fresh machine with only Python 3.11:
#   ./dev.sh run    set up (once) and run the main job: simulator + manager as processes over Zenoh
#   ./dev.sh test   set up (once) and run the whole test suite, one pytest-xdist worker per core
#                   (`./dev.sh test -n 0 -k NAME`: serially, without the workers' start-up)
# The setup installs torch==2.13.0, CPU build, BEFORE the project, so that the project's torch
# requirement is already met and pip never pulls a multi-GB CUDA build: the wheel pip's
# find-links hold on this machine if there is one (no download), else PyTorch's CPU index.
# A second run with nothing changed skips the installs (a stamp keyed on pyproject.toml).
set -euo pipefail
cd "$(dirname "$0")"
PY=${PYTHON:-python3.11}
command -v "$PY" >/dev/null 2>&1 || PY=python3
VENV=.venv
stamp="$VENV/.installed-$(sha256sum pyproject.toml | cut -c1-16)"
if [ ! -f "$stamp" ]; then
    echo "dev.sh: setting up $VENV (first run, or pyproject.toml changed): torch (CPU), then the project with every extra; a few minutes"
    [ -x "$VENV/bin/python" ] || "$PY" -m venv "$VENV"
    pip=("$VENV/bin/python" -m pip install -q --disable-pip-version-check)
    "${pip[@]}" --no-deps --no-index torch==2.13.0 2>/dev/null \
        || "${pip[@]}" --no-deps torch==2.13.0 --index-url https://download.pytorch.org/whl/cpu
    "${pip[@]}" torch==2.13.0  # its dependencies, from the usual index (torch is there)
    "${pip[@]}" -e '.[dev,manager,gym,sb3,tensorboard,render,plots,window,ray]' --config-settings editable_mode=compat
    rm -f "$VENV"/.installed-*
    touch "$stamp"
fi
cmd=${1:-run}
shift || true
case "$cmd" in
    run)  exec "$VENV/bin/hybrid-run" "$@" ;;
    test) exec "$VENV/bin/python" -m pytest -n auto --dist loadgroup "$@" ;;
    *)    echo "usage: ./dev.sh run|test [args...]" >&2; exit 2 ;;
esac
