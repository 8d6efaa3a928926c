"""Releases: one version everywhere, and the built wheel (not the editable checkout) carries
everything `birm` needs: built, installed into a clean venv away from the checkout, it runs a
short `birm simulate` and `birm compare`."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from importlib import metadata
from pathlib import Path

import pytest
from typer.testing import CliRunner

from cli.app import app

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("planner", "birm_logs", "cli")
DATA_SUFFIXES = (".urdf", ".toml", ".proto", ".pyi", "py.typed")
"""Files beside the modules that the wheel must carry (package data, stubs, markers)."""


def test_version_is_the_installed_distributions() -> None:
    from birm_logs import __version__ as logs_version
    from planner import load_scenario, make_planner, run_info_for

    version = metadata.version("birm")
    result = CliRunner().invoke(app, ["--version"])
    assert result.exit_code == 0
    assert result.stdout.startswith(f"birm {version} ")
    sc = load_scenario("bridge-i")
    assert run_info_for(sc, make_planner("wpinv", sc)).software_version == version
    assert logs_version == version


def test_version_is_semver_and_has_a_changelog_entry() -> None:
    version = metadata.version("birm")
    assert re.fullmatch(r"\d+\.\d+\.\d+", version), version
    changelog = (ROOT / "CHANGELOG.md").read_text()
    assert re.search(rf"^## \[{re.escape(version)}\] - \d{{4}}-\d{{2}}-\d{{2}}$", changelog, re.M)


# ------------------------------------------------------------------ the wheel


def _source_copy(dst: Path) -> Path:
    """What the sdist would hold, so that building leaves no build/ or egg-info in the
    checkout."""
    dst.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, dst / name)
    for pkg in PACKAGES:
        shutil.copytree(
            ROOT / pkg, dst / pkg, ignore=shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc")
        )
    return dst


def _expected_members() -> set[str]:
    members = set()
    for pkg in PACKAGES:
        for path in (ROOT / pkg).rglob("*"):
            if "__pycache__" in path.parts or not path.is_file():
                continue
            if path.suffix == ".py" or path.name.endswith(DATA_SUFFIXES):
                members.add(path.relative_to(ROOT).as_posix())
    return members


def _clean_venv(venv: Path) -> Path:
    """A venv without pip and without the checkout, whose site-packages reaches this test
    venv's third-party distributions through a .pth file (installing them again would cost
    minutes). The .pth hooks of those distributions run (pinocchio's cmeel prefix needs its
    own), except the editable birm's, which would put the checkout back on the path."""
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    site = Path(sysconfig.get_path("purelib", vars={"base": str(venv), "platbase": str(venv)}))
    deps = sysconfig.get_path("purelib")
    (site / "_birm_test_deps.py").write_text(
        "import os, site, sys\n"
        f"DEPS = {deps!r}\n"
        "sys.path.append(DEPS)\n"
        "for name in sorted(os.listdir(DEPS)):\n"
        "    if name.endswith('.pth') and 'birm' not in name:\n"
        "        site.addpackage(DEPS, name, None)\n"
    )
    (site / "_birm_test_deps.pth").write_text("import _birm_test_deps\n")
    return venv


@pytest.mark.slow
def test_built_wheel_runs_simulate_and_compare_away_from_the_checkout(tmp_path: Path) -> None:
    src = _source_copy(tmp_path / "src")
    wheels = tmp_path / "wheels"
    pip = [sys.executable, "-m", "pip"]
    build = [*pip, "wheel", "-q", "--no-deps", "--no-build-isolation", "-w", str(wheels)]
    subprocess.run([*build, str(src)], check=True)
    (wheel,) = wheels.glob("birm-*.whl")

    names = set(zipfile.ZipFile(wheel).namelist())
    missing = _expected_members() - names
    assert not missing, f"the wheel lacks {sorted(missing)}"
    assert any(n.endswith(".urdf") for n in names)
    assert any(n.endswith(".toml") and n.startswith("planner/") for n in names)
    entry_points = next(n for n in names if n.endswith(".dist-info/entry_points.txt"))
    assert "birm = cli.app:main" in zipfile.ZipFile(wheel).read(entry_points).decode()

    venv = _clean_venv(tmp_path / "venv")
    python = venv / "bin" / "python"
    subprocess.run(
        [*pip, "--python", str(python), "install", "-q", "--no-deps", "--no-index", str(wheel)],
        check=True,
    )

    work = tmp_path / "work"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    # The numba kernels would compile afresh for the new install (their cache is keyed by the
    # file's path and time): 15-20 s of CPU that test nothing about the wheel. Plain Python
    # runs the same kernels; the compiled ones are what the rest of the suite runs.
    env["NUMBA_DISABLE_JIT"] = "1"

    def run(*args: str) -> str:
        done = subprocess.run(
            args, cwd=work, env=env, capture_output=True, text=True, check=False, timeout=300
        )
        assert done.returncode == 0, done.stderr
        return done.stdout

    where = json.loads(
        run(
            str(python),
            "-c",
            "import json, sys, importlib.resources as r, planner, birm_logs, cli; "
            "print(json.dumps({'files': [planner.__file__, birm_logs.__file__, cli.__file__], "
            "'toml': str(r.files('planner')), 'path': sys.path}))",
        )
    )
    for f in [*where["files"], where["toml"]]:
        assert Path(f).is_relative_to(venv), f"{f} is not the installed wheel's"
    on_path = [p for p in where["path"] if p and Path(p).resolve() == ROOT]
    assert not on_path, where["path"]

    birm = str(venv / "bin" / "birm")
    assert run(birm, "--version").startswith(f"birm {metadata.version('birm')} ")
    run(birm, "simulate", "bridge-i", "-p", "wpinv", "-o", "run.mcap", "--cycles", "50")
    (row,) = json.loads(run(birm, "compare", "run.mcap", "--json"))
    assert row["cycles"] == 50
    assert row["planner"] == "wpinv"
