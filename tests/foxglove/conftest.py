from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import pytest

from birm_logs.runs.recorded_runs import record_simulation
from planner.world.scenario import load_scenario

CYCLES = 120

# Runs in a fresh interpreter (-I: no cwd, no PYTHONPATH, no user site) that cannot import birm
# (its editable install is on the venv's path, so a finder refuses its three packages): what a
# user with only mcap, mcap-protobuf-support and foxglove-schemas-protobuf has.
_DECODE = textwrap.dedent(
    """
    import importlib.abc, json, sys

    class _NoBirm(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] in ("planner", "birm_logs", "cli"):
                raise ImportError(f"{name} must not be importable here")
            return None

    sys.meta_path.insert(0, _NoBirm())
    try:
        import birm_logs  # noqa: F401
    except ImportError:
        pass
    else:
        raise SystemExit("birm_logs is importable")

    from google.protobuf.json_format import MessageToDict
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory
    from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
    from foxglove_schemas_protobuf.JointStates_pb2 import JointStates
    from foxglove_schemas_protobuf.Log_pb2 import Log
    from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

    PUBLISHED = {"/tf": FrameTransforms, "/joint_states": JointStates, "/birm/log": Log,
                 "/birm/scene": SceneUpdate}
    out = {}
    with open(sys.argv[1], "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages(
            topics=["/tf", "/joint_states", "/birm/log", "/birm/scene", "/robot_description"]
        ):
            entry = out.setdefault(channel.topic, {"schema": schema.name, "messages": []})
            d = MessageToDict(decoded, preserving_proto_field_name=True,
                              always_print_fields_with_no_presence=True)
            cls = PUBLISHED.get(channel.topic)
            if cls is not None:  # the published class reads the same message
                assert MessageToDict(cls.FromString(message.data), preserving_proto_field_name=True,
                                     always_print_fields_with_no_presence=True) == d
            entry["messages"].append({"log_time": message.log_time, "msg": d})
    json.dump(out, sys.stdout)
    """
)


def decode_without_birm(path: Path) -> dict[str, Any]:
    """Every Foxglove channel of ``path`` decoded in a process that cannot import birm."""
    p = subprocess.run(
        [sys.executable, "-I", "-c", _DECODE, str(path)],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert p.returncode == 0, p.stderr
    return dict(json.loads(p.stdout))


@pytest.fixture(scope="session")
def sim_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A short closed-loop run of the paper's planner on Bridge-I, recorded with the channels."""
    out = tmp_path_factory.mktemp("foxglove") / "sim.mcap"
    record_simulation(load_scenario("bridge-i"), "ke-alm", out, cycles=CYCLES, platform_drift_m=0.3)
    return out


@pytest.fixture(scope="session")
def decoded(sim_log: Path) -> dict[str, Any]:
    return decode_without_birm(sim_log)
