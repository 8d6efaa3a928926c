"""The README's example of a user's own loop (section "Your own robot, your own loop") runs as
written, on a 3-joint arm that is not the BIRM, and gives the metrics it promises."""

from __future__ import annotations

import contextlib
import re
import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ARM3 = ROOT / "tests" / "any_robot" / "arm3.urdf"


def _example() -> str:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split("## Your own robot, your own loop", 1)[1]
    (code,) = re.findall(r"```python\n(.*?)```", section.split("\n## ", 1)[0], re.S)
    return str(code)


def test_the_readme_example_records_and_compares(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = _example()
    assert len(code.splitlines()) <= 25  # "a 20-line example" (as ruff formats it)
    shutil.copy(ARM3, tmp_path / "my_arm.urdf")
    with contextlib.chdir(tmp_path):
        namespace: dict[str, object] = {}
        exec(compile(code, "README.md", "exec"), namespace)
    metrics = namespace["metrics"]
    assert isinstance(metrics, dict)
    assert metrics["cycles"] == 500 and metrics["kinetic_energy_mean"] > 0
    assert metrics["tracking_error_rms"] is None
    assert "no reference" in metrics["tracking_error_reason"]
    assert "position_violations_2" in metrics and metrics["position_violations"] == 0
    assert "no reference" in capsys.readouterr().out
