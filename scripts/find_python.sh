#!/usr/bin/env bash
# Prints the path of a Python >= 3.12 interpreter, preferring 3.12 (what the project is developed and tested
# on): python3.12 on PATH if it really runs (pyenv shims exist even when no such version is selected), then
# a pyenv-installed 3.12.x, then any newer python3 on PATH or in pyenv.
set -u
ok() { "$1" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 12) else 1)' >/dev/null 2>&1; }
on_path() {
  if command -v "$1" >/dev/null 2>&1 && ok "$1"; then
    "$1" -c 'import sys; print(sys.executable)'
    exit 0
  fi
}
in_pyenv() {
  command -v pyenv >/dev/null 2>&1 || return 0
  local root v
  root=$(pyenv root)
  for v in $(pyenv versions --bare 2>/dev/null | grep -E "$1" | sort -V -r); do
    if ok "$root/versions/$v/bin/python3"; then
      echo "$root/versions/$v/bin/python3"
      exit 0
    fi
  done
}
on_path python3.12
in_pyenv '^3\.12(\.|$)'
on_path python3
in_pyenv '^3\.(1[3-9]|[2-9][0-9])(\.|$)' 
echo "no Python >= 3.12 found: install one (e.g. pyenv install 3.12) and rerun" >&2
exit 1
