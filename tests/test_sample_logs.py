"""The committed sample logs: `compare --json` equals the expected output next to each, and a
fresh regeneration gives the same cycles (so a change that alters the planner's behaviour shows
up here and the samples are regenerated on purpose)."""

from __future__ import annotations

import importlib.util
import json
import math
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

import birm_logs
from birm_logs.analysis.metrics import compare_metrics

ROOT = Path(__file__).resolve().parents[1] / "sample_logs"


def _generator() -> ModuleType:
    spec = importlib.util.spec_from_file_location("sample_generate", ROOT / "generate.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


GEN = _generator()
SAMPLES = [s.name for s in GEN.SAMPLES]


def _same(a: object, b: object) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return (math.isnan(a) and math.isnan(b)) or math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12)
    return a == b


def test_every_sample_is_committed_and_small() -> None:
    for name in SAMPLES:
        log = ROOT / f"{name}.mcap"
        assert log.exists(), f"missing {log}: run python sample_logs/generate.py"
        assert log.stat().st_size < 5_000_000
        assert (ROOT / f"{name}.compare.json").exists()


@pytest.mark.parametrize("name", SAMPLES)
def test_compare_equals_the_expected_output(name: str, tmp_path: Path) -> None:
    log = ROOT / f"{name}.mcap"
    if name.endswith(".truncated"):
        with pytest.raises(birm_logs.LogError):
            birm_logs.read_cycles(log)
        recovered = tmp_path / "recovered.mcap"
        birm_logs.recover(log, recovered)
        row = compare_metrics(recovered)
    else:
        row = compare_metrics(log)
    row["log"] = log.name
    expected = json.loads((ROOT / f"{name}.compare.json").read_text())
    for key in GEN.MACHINE_DEPENDENT_KEYS:
        row.pop(key, None)
        expected.pop(key, None)
    row = json.loads(json.dumps(row))  # the same JSON round trip the expected file went through
    assert row.keys() == expected.keys()
    drift = {k: (row[k], expected[k]) for k in row if not _same(row[k], expected[k])}
    assert not drift


@pytest.mark.slow
def test_regenerated_samples_have_the_committed_cycles(tmp_path: Path) -> None:
    GEN.generate(tmp_path)
    for name in SAMPLES:
        if name.endswith(".truncated"):
            continue  # its bytes depend on where the chunks fell; its intact twin is checked
        new = birm_logs.read_cycles(tmp_path / f"{name}.mcap")
        old = birm_logs.read_cycles(ROOT / f"{name}.mcap")
        assert len(new) == len(old), name
        for col in old.columns:
            if col in ("solve_time", "timestamp"):
                continue  # the recording machine's wall clock
            a, b = old[col].to_numpy(), new[col].to_numpy()
            if a.dtype.kind == "f":
                # round-off may differ between BLAS builds; behaviour changes are far larger
                assert np.allclose(a, b, rtol=1e-6, atol=1e-9, equal_nan=True), (name, col)
            elif len(a) and isinstance(a[0], np.ndarray) and a[0].dtype.kind == "f":
                # per-cycle arrays (rows, distances): the same tolerance, element by element
                # (0.0 and -0.0 are the same number)
                assert all(
                    x.shape == y.shape and np.allclose(x, y, rtol=1e-6, atol=1e-9, equal_nan=True)
                    for x, y in zip(a, b, strict=True)
                ), (name, col)
            else:
                assert [repr(x) for x in a] == [repr(x) for x in b], (name, col)


def test_the_samples_fit_their_budget() -> None:
    total = sum(p.stat().st_size for p in ROOT.iterdir() if p.is_file())
    assert total <= GEN.BUDGET_BYTES, f"sample_logs/ holds {total / 1e6:.1f} MB"
