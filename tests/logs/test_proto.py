"""The committed generated modules match a fresh protoc run on schemas/."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from birm_logs.format.proto import generate

pytest.importorskip("grpc_tools")


def test_generated_modules_match_schemas(tmp_path: Path) -> None:
    generate.generate(tmp_path)
    committed = Path(generate.__file__).parent
    fresh = sorted(p.name for p in tmp_path.iterdir())
    assert fresh == ["cycle_pb2.py", "cycle_pb2.pyi"]
    for name in fresh:
        assert (tmp_path / name).read_text() == (committed / name).read_text(), (
            f"{name} is stale: run `python -m birm_logs.format.proto.generate`"
        )


def test_generated_module_has_no_runtime_version_pin() -> None:
    text = (Path(generate.__file__).parent / "cycle_pb2.py").read_text()
    assert "ValidateProtobufRuntimeVersion" not in text


def test_schema_version_lives_in_the_proto() -> None:
    from birm_logs.format.names import SCHEMA_VERSION
    from birm_logs.format.proto import cycle_pb2

    assert SCHEMA_VERSION == cycle_pb2.SCHEMA_VERSION_CURRENT == 1


def test_cycle_fields_named_as_the_issue() -> None:
    from birm_logs.format.proto import cycle_pb2
    from planner.planners.cycle_record import CycleRecord

    proto = set(cycle_pb2.Cycle.DESCRIPTOR.fields_by_name)
    record = set(CycleRecord.__dataclass_fields__)
    assert proto == record


def test_import_in_fresh_interpreter() -> None:
    code = "from birm_logs.format.proto import cycle_pb2; print(cycle_pb2.Cycle(t=1.0).t)"
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        check=True,
        cwd=Path(generate.ROOT),
    )
    assert out.stdout.strip() == "1.0"
