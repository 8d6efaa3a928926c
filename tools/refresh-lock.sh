#!/usr/bin/env bash
# Refresh requirements/lock.txt: resolve birm and all its extras afresh (the newest versions
# pyproject.toml allows, today) in a scratch venv and pin every installed distribution.
#
#   bash tools/test-newest.sh && bash tools/refresh-lock.sh
#   git diff requirements/lock.txt; bash .ci/run; commit
#
# The lock is a pip constraints file, given as PIP_CONSTRAINT (which, unlike -c, also pins
# the build backend in pip's isolated build): the README's two commands and so .ci/run do
#   PIP_CONSTRAINT=requirements/lock.txt .venv/bin/pip install -e '.[test]'
# It is resolved for CPython 3.11 on Linux x86_64; elsewhere the same pins apply where they
# have wheels.
source "$(dirname "$0")/newest-venv.sh"
{
  echo "# birm's locked dependencies: a pip constraints file, used as"
  echo "#   PIP_CONSTRAINT=requirements/lock.txt pip install -e '.[test]'"
  echo "# Written by tools/refresh-lock.sh (do not edit by hand) with $("$scratch/venv/bin/python" -V),"
  echo "# $(uname -sm). tools/test-newest.sh runs the tests on what the next refresh would pin."
  newest_pins
} > requirements/lock.txt.new
mv requirements/lock.txt.new requirements/lock.txt
echo "wrote requirements/lock.txt ($(grep -c '==' requirements/lock.txt) pins)"
