#!/bin/sh
# Resolve pyproject.toml's runtime and dev dependencies into requirements.lock, and the AlgoKit
# CLI's own venv into scripts/algokit/requirements.lock, with hashes.
# Usage: scripts/lock.sh PYTHON   (the Makefile's `make lock` passes the Python it found)
set -eu
# Extras stay on the pins (markdown-it-py[linkify,plugins]==4.3.0): a dependency that asks for a
# package with an extra (textual asks for markdown-it-py[linkify]) is otherwise not pinned in
# pip's --require-hashes mode, and the install fails as soon as that package has a newer release.
python=$1
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
"$python" -m venv "$tmp/venv"
"$tmp/venv/bin/pip" install --quiet --disable-pip-version-check "pip-tools>=7.4,<8"
"$tmp/venv/bin/pip-compile" --quiet --generate-hashes --allow-unsafe \
    --extra dev --output-file requirements.lock pyproject.toml
echo "wrote requirements.lock"
"$tmp/venv/bin/pip-compile" --quiet --generate-hashes --allow-unsafe \
    --output-file scripts/algokit/requirements.lock scripts/algokit/requirements.in
echo "wrote scripts/algokit/requirements.lock (the AlgoKit CLI's own venv)"
