#!/usr/bin/env bash
# Run the test suite against the newest dependency versions pyproject.toml allows, ignoring
# requirements/lock.txt, in a scratch venv: shows breakage from new releases (a new numpy,
# pandas, protobuf, DuckDB major...) before tools/refresh-lock.sh moves the lock onto them.
# Not part of .ci/run, whose installs are locked.
#
#   bash tools/test-newest.sh [pytest args...]
set -euo pipefail
cd "$(dirname "$0")/.."

python=${PYTHON:-python3}
scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT

"$python" -m venv "$scratch/venv"
"$scratch/venv/bin/pip" install -q --upgrade --upgrade-strategy eager -e '.[test,fleet]'
echo "+ newest allowed versions that differ from requirements/lock.txt:"
"$scratch/venv/bin/pip" freeze --all --exclude-editable --exclude pip \
  | LC_ALL=C sort -f | comm -23 - <(grep -v '^#' requirements/lock.txt | LC_ALL=C sort -f) || true
"$scratch/venv/bin/python" -m pytest -q "$@"
