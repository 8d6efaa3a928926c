#!/usr/bin/env bash
# Refresh requirements/lock.txt: resolve birm and all its extras afresh (the newest versions
# pyproject.toml allows, today) in a scratch venv and pin every installed distribution.
#
#   bash tools/refresh-lock.sh            # then: bash tools/test-newest.sh passed? review the
#                                         # diff of requirements/lock.txt, run .ci/run, commit
#
# The lock is a pip constraints file: `PIP_CONSTRAINT=requirements/lock.txt pip install -e '.[test]'`
# installs exactly these versions of whatever it needs (the README's two commands and .ci/run
# do). It is resolved for CPython 3.11 on Linux x86_64; on another platform the same pins
# apply where they have wheels.
set -euo pipefail
cd "$(dirname "$0")/.."

python=${PYTHON:-python3}
scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT

"$python" -m venv "$scratch/venv"
"$scratch/venv/bin/pip" install -q -e '.[test,fleet]'
{
  echo "# birm's locked dependencies: a pip constraints file, used as"
  echo "#   PIP_CONSTRAINT=requirements/lock.txt pip install -e '.[test]'"
  echo "# Written by tools/refresh-lock.sh (do not edit by hand) with $("$scratch/venv/bin/python" -V),"
  echo "# $(uname -sm). tools/test-newest.sh runs the tests on what the next refresh would pin."
  "$scratch/venv/bin/pip" freeze --all --exclude-editable --exclude pip | LC_ALL=C sort -f
} > requirements/lock.txt.new
mv requirements/lock.txt.new requirements/lock.txt
echo "wrote requirements/lock.txt ($(grep -c '==' requirements/lock.txt) pins)"
