# Sourced by tools/refresh-lock.sh and tools/test-newest.sh: a scratch venv ($scratch/venv,
# removed on exit) holding birm (editable) with every extra, each dependency at the newest
# version pyproject.toml allows, ignoring requirements/lock.txt.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT
"${PYTHON:-python3}" -m venv "$scratch/venv"
PIP_CONSTRAINT= "$scratch/venv/bin/pip" install -q --upgrade --upgrade-strategy eager -e '.[test,fleet]'

newest_pins() {
  "$scratch/venv/bin/pip" freeze --all --exclude-editable --exclude pip | LC_ALL=C sort -f
}
