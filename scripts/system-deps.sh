#!/bin/sh
# Install the Debian packages the tests cross-check against, if they are missing:
#   ipfs-cid   `ipfs_cid FILE` prints the CIDs `ipfs add` would give (content store tests)
#   chromium   headless browser for the web dashboard's end-to-end tests
# Needs root and apt-get; otherwise it names what is missing and fails.
set -eu
missing=""
command -v ipfs_cid >/dev/null 2>&1 || missing="$missing ipfs-cid"
command -v chromium >/dev/null 2>&1 || missing="$missing chromium"
[ -z "$missing" ] && exit 0
if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    echo "installing Debian packages:$missing"
    if ! apt-get install -y -q --no-install-recommends $missing >/tmp/lmm-apt.log 2>&1; then
        apt-get update -q >/tmp/lmm-apt.log 2>&1 || true
        apt-get install -y -q --no-install-recommends $missing >>/tmp/lmm-apt.log 2>&1 \
            || { echo "error: apt-get could not install$missing (see /tmp/lmm-apt.log)" >&2; exit 1; }
    fi
else
    echo "error: the tests need the Debian packages$missing; install them (sudo apt-get install$missing)" >&2
    exit 1
fi
