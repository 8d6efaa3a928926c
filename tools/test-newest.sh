#!/usr/bin/env bash
# Run the test suite against the newest dependency versions pyproject.toml allows, ignoring
# requirements/lock.txt, in a scratch venv: shows breakage from new releases (a new numpy,
# pandas, protobuf, DuckDB major...) before tools/refresh-lock.sh moves the lock onto them.
# Not part of .ci/run, whose installs are locked.
#
#   bash tools/test-newest.sh [pytest args...]
source "$(dirname "$0")/newest-venv.sh"
echo "+ newest allowed versions that differ from requirements/lock.txt:"
newest_pins | comm -23 - <(grep -v '^#' requirements/lock.txt | LC_ALL=C sort -f) || true
"$scratch/venv/bin/python" -m pytest -q "$@"
