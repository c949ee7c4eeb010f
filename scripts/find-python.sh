#!/bin/sh
# Print the path of a Python >= 3.12 (Puya needs it), or one error line and exit 1.
# Looks at $PYTHON, then python3.12/3.13/3.14/python3 on PATH, then pyenv's versions.
ok() { "$1" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 12) else 1)' 2>/dev/null; }
for cand in "${PYTHON:-}" python3.12 python3.13 python3.14 python3; do
    [ -n "$cand" ] || continue
    path=$(command -v "$cand" 2>/dev/null) || continue
    if ok "$path"; then echo "$path"; exit 0; fi
done
root=${PYENV_ROOT:-$HOME/.pyenv}
for dir in $(ls -d "$root"/versions/3.1[2-9]* 2>/dev/null | sort -V); do
    for exe in "$dir"/bin/python3.1[2-9] "$dir"/bin/python3; do
        if [ -x "$exe" ] && ok "$exe"; then echo "$exe"; exit 0; fi
    done
done
echo "error: no Python >= 3.12 found (tried \$PYTHON, python3.12+, python3 and pyenv versions); install one, or set PYTHON=/path/to/python3.12" >&2
exit 1
