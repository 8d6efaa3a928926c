"""Foxglove's well-known channels in birm logs (issue 17): they decode without birm, /tf is
pinocchio's kinematics, rerun reads /tf as transforms, analysis ignores them."""

from __future__ import annotations

import itertools
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest

import birm_logs
from birm_logs.io.recovery import recover
from birm_logs.runs.log_diff import cycle_differences
from birm_logs.testing import synthetic_cycles
from planner.planners.registry import make_planner
from planner.robot.model import RobotModel
from planner.sim.run_info import run_info_for
from planner.world.scenario import load_scenario
from tests.foxglove.conftest import CYCLES, decode_without_birm

FOXGLOVE_TOPICS = {
    "/tf": "foxglove.FrameTransforms",
    "/joint_states": "foxglove.JointStates",
    "/birm/scene": "foxglove.SceneUpdate",
    "/robot_description": "std_msgs.String",
}
CHAIN = ["world", "platform", "base_link", "link1", "link2", "link3", "link4", "link5"]


@pytest.fixture(scope="module")
def info() -> Any:
    sc = load_scenario("bridge-i")
    return run_info_for(sc, make_planner("ke-alm", sc))


def _random_records(n: int, seed: int) -> list[Any]:
    """Cycles with q across the joint ranges and a tilted, shifted platform, with a status
    change in the middle."""
    rng = np.random.default_rng(seed)
    out = []
    for k, rec in enumerate(synthetic_cycles(n, dt=0.02)):
        rec.q = rng.uniform([-3, -1.4, 0.0, -1.9, -3], [3, 1.4, 1.1, 1.9, 3])
        quat = rng.normal(size=4)
        rec.base_pose = np.concatenate([rng.uniform(-2, 2, 3), quat / np.linalg.norm(quat)])
        rec.status = "infeasible" if k == n // 2 else "ok"
        out.append(rec)
    return out


def _pose(tf: dict[str, Any]) -> pin.SE3:
    t, r = tf["translation"], tf["rotation"]
    quat = pin.Quaternion(r["w"], r["x"], r["y"], r["z"])
    return pin.SE3(quat.matrix(), np.array([t["x"], t["y"], t["z"]]))


def test_every_channel_decodes_without_birm(sim_log: Path, decoded: dict[str, Any]) -> None:
    for topic, schema in FOXGLOVE_TOPICS.items():
        assert decoded[topic]["schema"] == schema
    run = birm_logs.read_run(sim_log)
    cycles = birm_logs.read_cycles(sim_log)
    # the URDF, once
    (desc,) = decoded["/robot_description"]["messages"]
    assert desc["msg"]["data"] == run.urdf
    # the fixed links on /tf once, then one /tf and one /joint_states per cycle, joint names
    # from the URDF, the logged q and dq
    fixed, *moving = decoded["/tf"]["messages"]
    assert len(moving) == CYCLES
    assert {(t["parent_frame_id"], t["child_frame_id"]) for t in fixed["msg"]["transforms"]} == {
        ("platform", "base_link"),
        ("link5", "ee"),
    }
    states = decoded["/joint_states"]["messages"]
    assert len(states) == CYCLES
    names = RobotModel(run.urdf).joint_names
    for k, m in enumerate(states):
        joints = m["msg"]["joints"]
        assert [j["name"] for j in joints] == names
        assert [j["position"] for j in joints] == [cycles[f"q_{i}"][k] for i in range(5)]
        assert [j["velocity"] for j in joints] == [cycles[f"dq_{i}"][k] for i in range(5)]
    # the scene: the bridge as triangles and the capsules in their links' frames, once; then the
    # nearest pair as a line, decimated
    static, *lines = decoded["/birm/scene"]["messages"]
    ents = {e["id"]: e for e in static["msg"]["entities"]}
    members = [o["name"] for o in run.obstacles]
    for name in members:
        tri = ents[f"bridge/{name}"]["triangles"][0]
        assert ents[f"bridge/{name}"]["frame_id"] == "world"
        assert len(tri["points"]) >= 12 and len(tri["points"]) % 3 == 0
    capsules = [e for e in ents.values() if e["id"].startswith("capsule/")]
    assert {e["frame_id"] for e in capsules} <= set(CHAIN) and len(capsules) == 4
    assert all(e["frame_locked"] for e in capsules)
    assert 2 <= len(lines) < CYCLES  # 0.5 Hz of log time at Δt = 0.02 s: every 100th cycle
    at = {m["log_time"]: k for k, m in enumerate(states)}
    for m in lines:
        (ent,) = m["msg"]["entities"]
        (line,) = ent["lines"]
        a, b = (np.array([p["x"], p["y"], p["z"]]) for p in line["points"])
        clearance = cycles["min_clearance"][at[m["log_time"]]]
        assert abs(np.linalg.norm(b - a) - clearance) < 1e-3  # the line is the recorded gap
        red = line["color"]["r"] > 0.8 and line["color"]["g"] < 0.2
        assert red == (clearance <= run.d_s)


def test_tf_chain_is_pinocchio_fk(tmp_path: Path, info: Any) -> None:
    path = tmp_path / "tf.mcap"
    records = _random_records(30, seed=4)
    with birm_logs.Recorder(path, info) as rec:
        for r in records:
            rec.write(r)
        rec.event("operator note", "warning")
    decoded = decode_without_birm(path)
    model = RobotModel(info.urdf)

    def entries(m: dict[str, Any]) -> dict[tuple[str, str], Any]:
        return {(t["parent_frame_id"], t["child_frame_id"]): t for t in m["msg"]["transforms"]}

    fixed, *per_cycle = (entries(m) for m in decoded["/tf"]["messages"])
    frames = [{**fixed, **e} for e in per_cycle]
    assert len(frames) == len(records)
    worst = 0.0
    for r, tfs in zip(records, frames, strict=True):
        placements = model.joint_placements(r.q)
        R_b = pin.Quaternion(r.base_pose[6], *r.base_pose[3:6]).matrix()
        base = pin.SE3(R_b, r.base_pose[:3])
        pose = pin.SE3.Identity()
        for k, (parent, child) in enumerate(itertools.pairwise(CHAIN)):
            pose = pose * _pose(tfs[(parent, child)])
            if k >= 2:  # link1 … link5: the joint frames
                R, p = placements[k - 2]
                want = base * pin.SE3(R, p)
                err = max(
                    np.abs(pose.rotation - want.rotation).max(),
                    np.abs(pose.translation - want.translation).max(),
                )
                worst = max(worst, err)
        ee = pose * _pose(tfs[("link5", "ee")])
        assert np.allclose(ee.translation, R_b @ model.fk(r.q) + r.base_pose[:3], atol=1e-9)
    assert worst < 1e-9
    # the status change and the event on /birm/log, as foxglove.Log
    logs = [m["msg"] for m in decoded["/birm/log"]["messages"]]
    texts = [m["message"] for m in logs]
    assert f"cycle {len(records) // 2}: status ok -> infeasible" in texts
    assert f"cycle {len(records) // 2 + 1}: status infeasible -> ok" in texts
    note = logs[texts.index("operator note")]
    assert note["level"] == "WARNING" and note["name"] == "birm"


def test_analysis_reads_birm_cycle_alone(tmp_path: Path, info: Any) -> None:
    """--no-foxglove gives a minimal log; read_cycles is the same with or without them."""
    records = _random_records(20, seed=1)
    paths = {}
    for fox in (True, False):
        paths[fox] = tmp_path / f"{fox}.mcap"
        with birm_logs.Recorder(paths[fox], info, foxglove=fox) as rec:
            for r in records:
                rec.write(r)
    assert cycle_differences(paths[True], paths[False], ignore=()) == []
    from mcap.reader import make_reader

    with paths[False].open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    assert {c.topic for c in summary.channels.values()} == {
        "/birm/cycle",
        "/birm/names",
        "/birm/event",
    }


def test_old_logs_without_the_channels_stay_readable() -> None:
    fixture = sorted((Path(__file__).parents[1] / "fixtures").rglob("*.mcap"))[0]
    assert len(birm_logs.read_cycles(fixture)) > 0


def test_recover_keeps_the_channels(tmp_path: Path, info: Any) -> None:
    path = tmp_path / "cut.mcap"
    with birm_logs.Recorder(path, info, chunk_size=16 << 10) as rec:
        for r in _random_records(200, seed=2):
            rec.write(r)
    data = path.read_bytes()
    cut = tmp_path / "cut-short.mcap"
    cut.write_bytes(data[: len(data) * 2 // 3])
    out = tmp_path / "recovered.mcap"
    report = recover(cut, out)
    assert 0 < report.cycles < 200
    got = decode_without_birm(out)
    # a chunk closed by size may split a cycle's messages: at most one per channel is off
    assert abs(len(got["/tf"]["messages"]) - (1 + report.cycles)) <= 1  # + the fixed links
    assert abs(len(got["/joint_states"]["messages"]) - report.cycles) <= 1
    assert len(got["/robot_description"]["messages"]) == 1


def test_rerun_reads_tf_as_transforms(sim_log: Path) -> None:
    """rerun-sdk's own MCAP loader (rr.chunk.McapReader, its `foxglove` decoder) turns /tf into
    Transform3D rows, one per parent→child entry."""
    import rerun as rr

    rows = 0
    columns: set[str] = set()
    children: set[str] = set()
    for chunk in rr.chunk.McapReader(sim_log).stream():
        if str(chunk.entity_path) == "/tf":
            batch = chunk.to_record_batch()
            if "Transform3D:translation" in batch.schema.names:
                rows += chunk.num_rows
                columns |= {n for n in batch.schema.names if n.startswith("Transform3D:")}
                children |= {c[0] for c in batch.column("Transform3D:child_frame").to_pylist()}
    assert rows == CYCLES * (len(CHAIN) - 2) + 2  # the fixed links (2) once
    assert children == set(CHAIN[1:]) | {"ee"}
    assert {"Transform3D:parent_frame", "Transform3D:quaternion"} <= columns


def test_patched_messages_are_the_published_classes_messages() -> None:
    """The per-cycle fast path gives the message the published class builds, for timestamps of
    every varint length (seconds 0 … 2**33, nanoseconds 0 … 10**9 - 1) and any doubles."""
    from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
    from foxglove_schemas_protobuf.JointStates_pb2 import JointStates

    from birm_logs.format.foxglove_messages import frame_transforms, joint_states, timestamp

    rng = np.random.default_rng(7)
    edges = [("world", "platform"), ("platform", "base_link"), ("base_link", "link1")]
    tf = frame_transforms(edges, {1: (0.0, 0.0, 0.5, 0.0, 0.0, 0.0, 1.0)}, 2)
    js = joint_states(["joint1", "joint2", "joint3"])
    stamps = [0, 1, 127, 128, 10**9 - 1, 10**9, 2**33 * 10**9 + 999_999_999]
    stamps += [int(x) for x in rng.integers(0, 2**62, 50)]
    for t_ns in stamps:
        v = rng.normal(size=14)
        v[3] = 0.0  # a zero is written out, and reads back as the class's zero
        got = FrameTransforms.FromString(tf.encode(t_ns, v))
        want = FrameTransforms()
        for i, (parent, child) in enumerate(edges):
            pose = (0.0, 0.0, 0.5, 0.0, 0.0, 0.0, 1.0) if i == 1 else v[7 * (i > 1) :][:7]
            e = want.transforms.add(parent_frame_id=parent, child_frame_id=child)
            e.timestamp.CopyFrom(timestamp(t_ns))
            e.translation.x, e.translation.y, e.translation.z = pose[:3]
            e.rotation.x, e.rotation.y, e.rotation.z, e.rotation.w = pose[3:]
        assert got == want
        w = rng.normal(size=6)
        states = JointStates.FromString(js.encode(t_ns, w))
        assert states.timestamp == timestamp(t_ns)
        assert [j.position for j in states.joints] == list(w[:3])
        assert [j.velocity for j in states.joints] == list(w[3:])


def test_recover_rebuilds_what_the_lost_first_chunk_held(tmp_path: Path, info: Any) -> None:
    """The URDF, the static scene and the fixed links are written once, in the first chunk;
    when that chunk is damaged, recover rebuilds them from the salvaged run description."""
    from mcap.reader import make_reader

    path = tmp_path / "log.mcap"
    with birm_logs.Recorder(path, info, chunk_size=16 << 10) as rec:
        for r in _random_records(200, seed=3):
            rec.write(r)
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    first = min(c.chunk_start_offset for c in summary.chunk_indexes)
    data = bytearray(path.read_bytes())
    data[first + 200] ^= 0xFF  # inside the first chunk's compressed records: its CRC fails
    damaged = tmp_path / "damaged.mcap"
    damaged.write_bytes(bytes(data))
    out = tmp_path / "recovered.mcap"
    report = recover(damaged, out)
    assert report.chunks_lost == 1 and report.cycles > 0
    got = decode_without_birm(out)
    (desc,) = got["/robot_description"]["messages"]
    assert desc["msg"]["data"] == info.urdf
    static = got["/birm/scene"]["messages"][0]["msg"]["entities"]
    assert {e["id"] for e in static} >= {f"bridge/{o['name']}" for o in info.obstacles}
    fixed = got["/tf"]["messages"][0]["msg"]["transforms"]
    assert {(t["parent_frame_id"], t["child_frame_id"]) for t in fixed} == {
        ("platform", "base_link"),
        ("link5", "ee"),
    }
