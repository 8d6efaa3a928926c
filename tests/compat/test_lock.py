"""The lock (requirements/lock.txt) is what both README commands install from, pins every
distribution birm and its extras need, and pins the build backend too."""

from __future__ import annotations

import re
import tomllib
from importlib import metadata
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parents[2]
LOCK = ROOT / "requirements" / "lock.txt"


def _pins() -> dict[str, str]:
    pins: dict[str, str] = {}
    for line in LOCK.read_text().splitlines():
        if not line or line.startswith("#"):
            continue
        m = re.fullmatch(r"([A-Za-z0-9][A-Za-z0-9._-]*)==([0-9][^\s;]*)", line)
        assert m, f"not an exact pin: {line!r}"
        name = canonicalize_name(m[1])
        assert name not in pins, f"{name} pinned twice"
        pins[name] = m[2]
    return pins


def _readme_commands() -> list[str]:
    """The first command line of each bash block at the top of README.md (.ci/run runs the
    second one, read the same way)."""
    blocks = re.findall(r"^```bash\n(.*?)^```$", (ROOT / "README.md").read_text(), re.M | re.S)
    return [next(line for line in b.splitlines() if line.strip()) for b in blocks[:2]]


def test_both_readme_commands_install_from_the_lock() -> None:
    commands = _readme_commands()
    assert len(commands) == 2
    for cmd in commands:
        # PIP_CONSTRAINT, not -c: only the variable also reaches pip's isolated build env
        assert re.search(r"PIP_CONSTRAINT=requirements/lock\.txt \S*pip install ", cmd), cmd


def _needed(extras: tuple[str, ...]) -> set[str]:
    """Every distribution that installing birm with `extras` pulls in, walked through the
    installed metadata (markers evaluated for this interpreter)."""
    visited: set[tuple[str, str]] = set()
    todo = [("birm", ""), *(("birm", e) for e in extras)]
    while todo:
        name, extra = todo.pop()
        if (name, extra) in visited:
            continue
        visited.add((name, extra))
        for spec in metadata.requires(name) or []:
            req = Requirement(spec)
            if req.marker is not None and not req.marker.evaluate({"extra": extra}):
                continue
            dep = canonicalize_name(req.name)
            todo += [(dep, ""), *((dep, e) for e in req.extras)]
    return {name for name, _ in visited} - {"birm"}


def test_lock_pins_every_needed_distribution() -> None:
    pins = _pins()
    optional = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"][
        "optional-dependencies"
    ]
    needed = _needed(tuple(optional))
    missing = needed - set(pins)
    assert not missing, f"not in the lock (run tools/refresh-lock.sh): {sorted(missing)}"


def test_lock_pins_the_build_backend() -> None:
    build = tomllib.loads((ROOT / "pyproject.toml").read_text())["build-system"]["requires"]
    pins = _pins()
    for spec in build:
        req = Requirement(spec)
        name = canonicalize_name(req.name)
        assert name in pins, f"build requirement {name} not pinned"
        assert req.specifier.contains(pins[name]), (spec, pins[name])


def test_lock_pins_satisfy_pyproject() -> None:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    specs = list(project["dependencies"])
    for extra in project["optional-dependencies"].values():
        specs += extra
    pins = _pins()
    for spec in specs:
        req = Requirement(spec)
        assert req.specifier.contains(pins[canonicalize_name(req.name)]), spec
