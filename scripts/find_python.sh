#!/usr/bin/env bash
# Prints the path of a Python >= 3.12 interpreter: python3.12/python3.13/python3 on PATH if they really run
# (pyenv shims exist even when no such version is selected), else the newest pyenv-installed 3.12+.
set -u
ok() { "$1" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 12) else 1)' >/dev/null 2>&1; }
for cand in python3.12 python3.13 python3.14 python3; do
  if command -v "$cand" >/dev/null 2>&1 && ok "$cand"; then
    "$cand" -c 'import sys; print(sys.executable)'
    exit 0
  fi
done
if command -v pyenv >/dev/null 2>&1; then
  root=$(pyenv root)
  for v in $(pyenv versions --bare 2>/dev/null | grep -E '^3\.(1[2-9]|[2-9][0-9])(\.|$)' | sort -V -r); do
    if ok "$root/versions/$v/bin/python3"; then
      echo "$root/versions/$v/bin/python3"
      exit 0
    fi
  done
fi
echo "no Python >= 3.12 found: install one (e.g. pyenv install 3.12) and rerun" >&2
exit 1
