#!/usr/bin/env bash
# The Python binding's tests, as CI runs them: a fresh virtualenv
# (target/pytest-venv), `pip install ./bindings/python` (maturin builds the
# module from the workspace, release profile), then pytest, which compares
# the module with the CLI (target/release/auvnav, built here first).
# Installs python3-venv where `python3 -m venv` cannot work. Exits non-zero
# on any failure.
set -euo pipefail
cd "$(dirname "$0")/../.."
if ! python3 -c 'import ensurepip, venv' >/dev/null 2>&1; then
    apt-get update && DEBIAN_FRONTEND=noninteractive apt-get install -y python3-venv
fi
cargo build --release --locked --bin auvnav
venv=target/pytest-venv
rm -rf "$venv"
python3 -m venv "$venv"
"$venv/bin/python" -m pip install --quiet --upgrade pip
"$venv/bin/python" -m pip install --quiet -r bindings/python/requirements-test.txt
"$venv/bin/python" -m pip install --quiet ./bindings/python
AUVNAV_BIN="$PWD/target/release/auvnav" "$venv/bin/python" -m pytest -q bindings/python/tests "$@"
