#!/bin/sh
# Resolve pyproject.toml's runtime and dev dependencies into requirements.lock, and the AlgoKit
# CLI's own venv into scripts/algokit/requirements.lock, with hashes.
# Usage: scripts/lock.sh PYTHON   (the Makefile's `make lock` passes the Python it found)
set -eu
python=$1
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
"$python" -m venv "$tmp/venv"
"$tmp/venv/bin/pip" install --quiet --disable-pip-version-check "pip-tools>=7.4,<8"
"$tmp/venv/bin/pip-compile" --quiet --generate-hashes --allow-unsafe --strip-extras \
    --extra dev --output-file requirements.lock pyproject.toml
echo "wrote requirements.lock"
"$tmp/venv/bin/pip-compile" --quiet --generate-hashes --allow-unsafe --strip-extras \
    --output-file scripts/algokit/requirements.lock scripts/algokit/requirements.in
echo "wrote scripts/algokit/requirements.lock (the AlgoKit CLI's own venv)"
