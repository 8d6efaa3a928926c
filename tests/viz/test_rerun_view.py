"""`birm view`'s .rrd read back with rerun-sdk's own reader (rerun.chunk.RrdReader): the active
set, pair distances and damper rows, status and events as text, the blueprint; robots of any
joint count; a log that would show nothing fails."""

from __future__ import annotations

import dataclasses
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

import birm_logs
from birm_logs.testing import synthetic_run_info
from cli.app import app
from planner.planners.cycle_record import CycleRecord

RrdReader = pytest.importorskip("rerun.chunk").RrdReader

SAMPLE = Path(__file__).parents[2] / "sample_logs" / "bridge-i.ke-alm.drift-0.2.mcap"


def view(log: Path, rrd: Path) -> None:
    result = CliRunner().invoke(app, ["view", str(log), "--save", str(rrd)])
    assert result.exit_code == 0, result.output
    assert rrd.is_file()


def entity_rows(rrd: Path) -> dict[str, list[dict[str, Any]]]:
    """Per entity, its per-cycle rows (a dict per row: timelines and components), by cycle."""
    rows: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for chunk in RrdReader(rrd).stream().to_chunks():
        if not chunk.is_static:
            rows[chunk.entity_path].extend(chunk.to_record_batch().to_pylist())
    for r in rows.values():
        r.sort(key=lambda row: row["cycle"])
    return rows


def scalars(rows: list[dict[str, Any]]) -> tuple[list[int], np.ndarray]:
    return [r["cycle"] for r in rows], np.array([r["Scalars:scalars"][0] for r in rows])


@pytest.fixture(scope="module")
def sample_rrd(tmp_path_factory: pytest.TempPathFactory) -> dict[str, list[dict[str, Any]]]:
    rrd = tmp_path_factory.mktemp("view") / "drift.rrd"
    view(SAMPLE, rrd)
    return entity_rows(rrd)


def test_sample_log_active_set_pairs_and_dampers(
    sample_rrd: dict[str, list[dict[str, Any]]],
) -> None:
    df = birm_logs.read_cycles(SAMPLE)
    n = len(df)
    rows = sample_rrd
    # the active set as text, one document per cycle
    docs = rows["/constraints/active"]
    assert [r["cycle"] for r in docs] == df["index"].tolist()
    for k in (int(np.flatnonzero([4 in a for a in df.active])[0]), 0):
        expect = "Ω⁻ j5 (joint5)" if 4 in df.active[k] else "none"
        assert docs[k]["TextDocument:text"] == [f"status: ok\nactive: {expect}"]
    # and as markers on the band: exactly the cycles where Ω⁻ / Ω⁺ of joint 5 was active
    for side, code in (("lower", 4), ("upper", 9)):
        cycles, y = scalars(rows[f"/plots/dq/j5/{side}_active"])
        on = np.flatnonzero([code in a for a in df.active])
        assert on.size > 0 and cycles == df["index"].to_numpy()[on].tolist()
        assert np.array_equal(y, df[f"{side}_4"].to_numpy()[on])
    for j in range(1, 5):  # joints 1..4 were never at a bound in this run
        assert f"/plots/dq/j{j}/lower_active" not in rows
    # one pair: distance, and its damper row A_r q̇_cmd ≤ b_r
    r = 12  # platform ↔ deck in this log
    assert df.distance_points[0][r] == "platform" and df.distance_obstacles[0][r] == "deck"
    cycles, d = scalars(rows["/plots/distance/platform/deck"])
    assert cycles == df["index"].tolist()
    assert np.array_equal(d, [x[r] for x in df.distances])
    dq = df[[f"dq_cmd_{i}" for i in range(5)]].to_numpy()
    a_dq = [a.reshape(-1, 5)[r] @ dq[k] for k, a in enumerate(df.a_rows)]
    assert np.allclose(scalars(rows["/plots/damper/platform/deck/a_dq"])[1], a_dq, rtol=1e-12)
    assert np.array_equal(scalars(rows["/plots/damper/platform/deck/b"])[1], [b[r] for b in df.b])
    # a pair measured in some cycles only has rows in those cycles
    some = [k for k, p in enumerate(df.distance_points) if "boom@edge" in set(p)]
    assert 0 < len(some) < n
    assert len(rows["/plots/distance/boom\\@edge/main_girder"]) == len(some)
    # status: a name at its changes (this run is ok throughout), never a number
    assert [(s["cycle"], s["TextLog:text"], s["TextLog:level"]) for s in rows["/log/status"]] == [
        (0, ["status ok"], ["INFO"])
    ]
    assert "/plots/solver/status" not in rows
    changes = rows["/log/active"]
    assert changes[0]["TextLog:text"] == ["active: none"] and len(changes) >= 3


def _blueprint_tree(rrd: Path) -> dict[str, dict[str, Any]]:
    reader = RrdReader(rrd)
    parts: dict[str, dict[str, Any]] = defaultdict(dict)
    for chunk in reader.stream(store=reader.blueprints()[0]).to_chunks():
        for row in chunk.to_record_batch().to_pylist():
            parts[chunk.entity_path.lstrip("/")].update(row)
    return parts


def test_blueprint_opens_on_3d_beside_energy_tracking_clearance(tmp_path: Path) -> None:
    from birm_logs.viz.rerun_view import log_to_rerun

    rrd = tmp_path / "bp.rrd"
    log_to_rerun(SAMPLE, save=rrd, chunk_rows=256)
    parts = _blueprint_tree(rrd)
    root_id = bytes(parts["viewport"]["ViewportBlueprint:root_container"][0])
    roots = [k for k in parts if k.startswith("container/") and k.endswith(_uuid(root_id))]
    root = parts[roots[0]]
    assert root["ContainerBlueprint:container_kind"] == [2]  # horizontal
    left, right = root["ContainerBlueprint:contents"]
    assert parts[left]["ViewBlueprint:class_identifier"] == ["3D"]
    assert parts[left]["ViewBlueprint:space_origin"] == ["/world"]
    beside = parts[right]
    assert beside["ContainerBlueprint:container_kind"] == [3]  # vertical
    first = beside["ContainerBlueprint:contents"][:3]
    assert [parts[v]["ViewBlueprint:space_origin"][0] for v in first] == [
        "/plots/energy",
        "/plots/tracking",
        "/plots/clearance",
    ]
    assert {parts[v]["ViewBlueprint:class_identifier"][0] for v in first} == {"TimeSeries"}
    kinds = {p.get("ViewBlueprint:class_identifier", [None])[0] for p in parts.values()}
    assert {"TextLog", "TextDocument"} <= kinds


def _uuid(raw: bytes) -> str:
    import uuid

    return str(uuid.UUID(bytes=raw))


# ---------------------------------------------------------------------- any robot
def chain_urdf(n: int) -> str:
    """A serial arm of n joints (joint 2 prismatic, the others revolute about alternating
    axes), a capsule per link, and an `ee` frame at the tip."""
    links, joints = ['<link name="base_link"/>'], []
    for j in range(1, n + 1):
        links.append(
            f'<link name="link{j}"><inertial><origin xyz="0 0 0.2"/><mass value="1"/>'
            '<inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>'
            f'<collision name="c{j}"><origin xyz="0 0 0.2"/>'
            '<geometry><cylinder radius="0.05" length="0.4"/></geometry></collision></link>'
        )
        kind = "prismatic" if j == 2 else "revolute"
        axis = "0 0 1" if j % 2 else "0 1 0"
        parent = "base_link" if j == 1 else f"link{j - 1}"
        joints.append(
            f'<joint name="arm_{j}" type="{kind}"><parent link="{parent}"/>'
            f'<child link="link{j}"/><origin xyz="0 0 {0.0 if j == 1 else 0.4}"/>'
            f'<axis xyz="{axis}"/><limit lower="-2" upper="2" velocity="1" effort="10"/></joint>'
        )
    joints.append(
        f'<link name="ee"/><joint name="ee_joint" type="fixed"><parent link="link{n}"/>'
        '<child link="ee"/><origin xyz="0 0 0.4"/></joint>'
    )
    return f'<?xml version="1.0"?><robot name="chain{n}">{"".join(links + joints)}</robot>'


STATUSES = ["ok"] * 10 + ["relaxed"] * 5 + ["infeasible"] * 2 + ["ok"] * 13


def chain_log(path: Path, n: int, cycles: int = len(STATUSES)) -> list[CycleRecord]:
    """A log of the n-joint chain robot: statuses, active bounds and rows, one event."""
    box = [[x, y, z] for x in (1.0, 2.0) for y in (-1.0, 1.0) for z in (0.0, 1.0)]
    info = dataclasses.replace(
        synthetic_run_info(),
        urdf=chain_urdf(n),
        ee_frame="ee",
        dt=0.01,
        limits={
            "q_min": [-2.0] * n,
            "q_max": [2.0] * n,
            "dq_max": [1.0] * n,
            "ddq_max": [2.0] * n,
        },
        obstacles=[{"name": "box", "vertices": box}],
        scenario="chain",
    )
    records = chain_records(n, cycles)
    with birm_logs.Recorder(path, info) as rec:
        for r in records:
            rec.write(r)
            if r.index == 12:
                rec.event("operator note: gust", "warning")
    return records


def chain_records(n: int, cycles: int) -> list[CycleRecord]:
    rng = np.random.default_rng(n)
    records = []
    for k in range(cycles):
        dq = 0.1 * np.cos(0.1 * k + np.arange(n))
        active = {3: [n - 1], 4: [2 * n - 1], 5: [2 * n + 1, 0]}.get(k % 7, [])
        records.append(
            CycleRecord(
                t=k * 0.01,
                index=k,
                q=0.3 * np.sin(0.1 * k + np.arange(n)),
                dq=dq,
                dq_cmd=dq + 1e-3,
                lower=np.full(n, -0.5),
                upper=np.full(n, 0.5),
                x=np.zeros(3),
                x_ref=np.zeros(3),
                xdot_ref=np.zeros(3),
                xdot_task=np.zeros(3),
                a_rows=rng.normal(0, 1, (2, n)),
                b=rng.uniform(0.1, 1.0, 2),
                distances=rng.uniform(0.5, 1.5, 2),
                distance_points=["c1", f"c{n}"],
                distance_obstacles=["box", "box"],
                active=active,
                status=STATUSES[k],  # type: ignore[arg-type]
                iterations=3,
            )
        )
    return records


@pytest.mark.parametrize("n", [3, 5, 7])
def test_any_robot_through_birm_view(tmp_path: Path, n: int) -> None:
    log = tmp_path / f"chain{n}.mcap"
    records = chain_log(log, n)
    cycles = len(records)
    rrd = tmp_path / f"chain{n}.rrd"
    view(log, rrd)
    rows = entity_rows(rrd)
    link = "/world/robot"
    for j in range(1, n + 1):  # the kinematic tree of the URDF, every joint frame per cycle
        link += f"/link{j}"
        assert len(rows[link]) == cycles, link
        assert len(rows[f"/plots/q/j{j}"]) == cycles
        assert len(rows[f"/plots/dq/j{j}/upper"]) == cycles
    assert f"/plots/q/j{n + 1}" not in rows
    # the active set names the URDF's joints and the pair of a damper row
    docs = {r["cycle"]: r["TextDocument:text"][0] for r in rows["/constraints/active"]}
    assert docs[3] == f"status: ok\nactive: Ω⁻ j{n} (arm_{n})"
    assert docs[4] == f"status: ok\nactive: Ω⁺ j{n} (arm_{n})"
    assert docs[12] == f"status: relaxed\nactive: row 1 c{n} ↔ box; Ω⁻ j1 (arm_1)"
    assert scalars(rows[f"/plots/dq/j{n}/lower_active"])[0] == [
        k for k in range(cycles) if k % 7 == 3
    ]
    assert scalars(rows[f"/plots/damper/c{n}/box/active"])[0] == [
        k for k in range(cycles) if k % 7 == 5
    ]
    a_dq = [r.a_rows[1] @ r.dq_cmd for r in records]
    assert np.allclose(scalars(rows[f"/plots/damper/c{n}/box/a_dq"])[1], a_dq, rtol=1e-12)
    status = [
        (r["cycle"], r["TextLog:text"][0], r["TextLog:level"][0]) for r in rows["/log/status"]
    ]
    assert status == [
        (0, "status ok", "INFO"),
        (10, "status relaxed", "WARN"),
        (15, "status infeasible", "ERROR"),
        (17, "status ok", "INFO"),
    ]
    events = rows["/log/events"]
    assert [(e["cycle"], e["TextLog:text"], e["TextLog:level"]) for e in events] == [
        (12, ["operator note: gust"], ["WARN"])
    ]
    names = {
        p["ViewBlueprint:space_origin"][0]: p["ViewBlueprint:display_name"][0]
        for p in _blueprint_tree(rrd).values()
        if "ViewBlueprint:display_name" in p
    }
    assert names["/plots/q"] == "q (rad; m for j2)"  # units from the URDF's joint types


# ---------------------------------------------------------------------- nothing to show
@pytest.mark.parametrize("case", ["no cycles", "no finite state"])
def test_view_of_nothing_fails_and_leaves_no_rrd(tmp_path: Path, case: str) -> None:
    log = tmp_path / "log.mcap"
    if case == "no cycles":
        chain_log(log, 3, cycles=0)
    else:
        records = chain_log(tmp_path / "src.mcap", 3, cycles=4)
        info = birm_logs.read_run(tmp_path / "src.mcap")
        with birm_logs.Recorder(log, info) as rec:
            for r in records:
                rec.write(dataclasses.replace(r, q=np.full(3, np.nan)))
    rrd = tmp_path / "out.rrd"
    result = CliRunner().invoke(app, ["view", str(log), "--save", str(rrd)])
    assert result.exit_code == 1
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("birm: error: ")
    assert "nothing to view" in lines[0]
    assert sorted(p.name for p in tmp_path.iterdir() if "rrd" in p.name) == []


def test_reading_a_log_never_needs_rerun() -> None:
    """read_cycles, read_run and compare in a process where `import rerun` fails."""
    import subprocess
    import sys

    code = (
        "import sys; sys.modules['rerun'] = None\n"
        "import birm_logs\n"
        f"df = birm_logs.read_cycles({str(SAMPLE)!r})\n"
        f"birm_logs.read_run({str(SAMPLE)!r})\n"
        "from birm_logs.analysis.metrics import compare_metrics\n"
        f"m = compare_metrics({str(SAMPLE)!r})\n"
        "assert len(df) == m['cycles'] == 1250\n"
        "assert not [k for k in sys.modules if k.startswith('rerun') and sys.modules[k]]\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr


def test_cycles_without_a_time_are_left_out(tmp_path: Path) -> None:
    import rerun as rr

    from birm_logs.viz.rerun_constraints import ConstraintChunk, ConstraintLogger

    records = chain_records(3, 6)[3:]
    records[1].t = float("nan")
    rec = rr.RecordingStream("birm-test")
    rrd = tmp_path / "c.rrd"
    rec.save(rrd)
    log = ConstraintLogger(rec, ["a", "b", "c"], timeline="time", sequence="cycle")
    for r in records:
        log.send(ConstraintChunk.from_record(r))
    rec.flush()
    rec.disconnect()
    assert log.rows == 2
    rows = entity_rows(rrd)
    docs = [(r["cycle"], r["TextDocument:text"][0]) for r in rows["/constraints/active"]]
    assert docs == [
        (3, "status: ok\nactive: Ω⁻ j3 (c)"),
        (5, "status: ok\nactive: row 1 c3 ↔ box; Ω⁻ j1 (a)"),
    ]
    assert scalars(rows["/plots/dq/j3/lower_active"]) == ([3], [-0.5])


def test_measured_only_log_views_without_planner_series(tmp_path: Path) -> None:
    """A user's own loop (tests/any_robot/own_loop.py): no command, band, rows or bridge."""
    from tests.any_robot.own_loop import record

    log = record(tmp_path / "arm7.mcap", 7, cycles=25)
    rrd = tmp_path / "arm7.rrd"
    view(log, rrd)
    rows = entity_rows(rrd)
    assert len(rows["/world/robot/link1/link2/link3/link4/link5/link6/link7"]) == 25
    assert len(rows["/plots/q/j7"]) == len(rows["/plots/energy/kinetic"]) == 25
    assert len(rows["/plots/tracking/error"]) == 25
    assert not [p for p in rows if p.endswith(("/command", "/lower", "/upper"))]
    assert not [p for p in rows if p.startswith(("/plots/distance", "/plots/damper"))]
    assert len(rows["/constraints/active"]) == 25


def test_live_sink_takes_a_loop_without_planner_vectors(tmp_path: Path) -> None:
    from birm_logs.viz.rerun_live import RerunLiveSink
    from tests.any_robot.own_loop import run_info

    rrd = tmp_path / "live3.rrd"
    sink = RerunLiveSink(run_info(3, 0.01), spawn=False, save=rrd)
    for k in range(5):
        q = np.array([0.1 * k, 0.2, -0.1])
        r = CycleRecord(t=0.01 * k, index=k, q=q, dq=np.zeros(3), x=np.zeros(3))
        sink.write(r)
    sink.close()
    rows = entity_rows(rrd)
    assert len(rows["/world/robot/link1/link2/link3"]) == len(rows["/plots/dq/j3/measured"]) == 5
    assert not [p for p in rows if p.endswith(("/command", "/lower", "/upper"))]
    docs = [row["TextDocument:text"][0] for row in rows["/constraints/active"]]
    assert docs == [f"status: {r.status}\nactive: none"] * 5
