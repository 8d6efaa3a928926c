"""The verdict machinery of tests/reproduction: the claims judged on synthetic metrics (each
part of each claim can flip its verdict), the variants built without touching the shipped files,
and one short real run through the script, from simulation to the written table."""

from __future__ import annotations

import copy
import hashlib
import math
import re
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from planner.robot.model import RobotModel, default_urdf_text
from planner.world.scenario import builtin_scenario_text
from tests.reproduction import claims
from tests.reproduction.variants import (
    ALL_VARIANTS,
    PROJECT,
    Variant,
    VariantError,
    build_scenario,
    ee_along_boom_urdf,
    set_toml_key,
)
from tests.reproduction.verdicts import (
    CLAIMS,
    FAILS,
    HOLDS,
    METHOD_1,
    METHOD_2,
    OURS,
    OURS_REFERENCE,
    PARTLY,
    PLANNERS,
)

VERDICT = {c.key: c for c in CLAIMS}


def _run(**over: Any) -> dict[str, Any]:
    m: dict[str, Any] = {
        "kinetic_energy_integral": 1.0,
        "tracking_error_rms": 1e-4,
        "tracking_error_max": 2e-4,
        "min_clearance": 0.1,
        "collision_cycles": 0,
        "position_violations": 0,
        "velocity_violations": 0,
        "acceleration_violations": 0,
        "acceleration_limit_ratio_max": 0.5,
        "relaxed_cycles": 0,
        "infeasible_cycles": 0,
        "solve_time_p50": 1e-3,
        "q_range": [0.1, 0.1, 1.0, 1.0, 1.0],
    }
    for j in range(5):
        m[f"acceleration_violations_{j}"] = 0
    m.update(over)
    return m


def paper_world() -> dict[str, dict[str, Any]]:
    """Metrics for which every claim of Sec. V holds as the paper states it."""
    ours = _run(kinetic_energy_integral=0.5, solve_time_p50=1e-4)
    m1 = _run(
        tracking_error_rms=1e-3,
        collision_cycles=3,
        min_clearance=-0.01,
        acceleration_violations=10,
        acceleration_violations_1=10,  # the paper's joint 2
    )
    m2 = _run(collision_cycles=5, acceleration_violations=4, acceleration_violations_1=4)
    return {OURS: ours, OURS_REFERENCE: dict(ours), METHOD_1: m1, METHOD_2: m2}


def _judge(key: str, m: dict[str, dict[str, Any]]) -> str:
    return VERDICT[key].judge(m, OURS).status


def test_every_claim_holds_in_the_paper_world() -> None:
    m = paper_world()
    for c in CLAIMS:
        v = c.judge(m, OURS)
        assert v.status == HOLDS, (c.key, v)
        assert v.failed == []


# (claim, planner, changes) -> the verdict they must give: each part of each claim matters.
CASES = [
    ("a", METHOD_1, {"collision_cycles": 0}, PARTLY),
    ("a", OURS, {"collision_cycles": 1}, PARTLY),
    ("b", OURS, {"tracking_error_max": 0.0857}, PARTLY),
    ("b", OURS, {"relaxed_cycles": 815}, HOLDS),  # the planner's flag alone is not judged
    ("b", OURS, {"acceleration_violations": 2}, PARTLY),
    ("b", METHOD_2, {"velocity_violations": 1}, PARTLY),
    ("b", METHOD_1, {"acceleration_violations_1": 0, "acceleration_violations_4": 9}, PARTLY),
    ("c", OURS, {"q_range": [0.1, 0.3, 0.15, 1.0, 1.0]}, PARTLY),
    ("c", OURS, {"q_range": [0.0, 0.3, 0.3, 0.2, 0.1]}, FAILS),
    ("c", OURS, {"q_range": [0.0, 1e-9, 0.3, 0.2, 0.1]}, HOLDS),
    ("d", OURS, {"kinetic_energy_integral": 0.95}, FAILS),  # within 10 %: a tie
    ("d", METHOD_2, {"kinetic_energy_integral": 0.52}, PARTLY),
    ("d", OURS, {"kinetic_energy_integral": 1.5}, FAILS),
    ("d", METHOD_2, {"kinetic_energy_integral": 0.4}, PARTLY),
    ("e", OURS, {"tracking_error_rms": 0.08}, PARTLY),
    ("e", METHOD_1, {"tracking_error_rms": 1e-5}, FAILS),
    ("e", METHOD_1, {"tracking_error_rms": 1.05e-4}, FAILS),
    ("f", METHOD_1, {"solve_time_p50": 1e-6}, PARTLY),
    ("f", OURS, {"solve_time_p50": 1.0}, FAILS),
]


@pytest.mark.parametrize(("key", "planner", "changes", "expected"), CASES)
def test_one_part_changes_the_verdict(
    key: str, planner: str, changes: dict[str, Any], expected: str
) -> None:
    m = paper_world()
    m[planner] = m[planner] | changes
    assert _judge(key, m) == expected


def test_the_project_shape_of_results() -> None:
    # The shape measured on Bridge-I (issue 13): M1 tracks, breaks joint 5's (not joint 2's)
    # acceleration limit and does not collide; M2 collides; ours gives up tracking, safely.
    m = paper_world()
    m[OURS] |= {
        "kinetic_energy_integral": 1.62,
        "tracking_error_rms": 0.024,
        "tracking_error_max": 0.0857,
        "relaxed_cycles": 1038,
    }
    m[METHOD_1] |= {
        "kinetic_energy_integral": 0.83,
        "collision_cycles": 0,
        "min_clearance": 0.118,
        "tracking_error_rms": 5e-5,
        "acceleration_violations_1": 0,
        "acceleration_violations_4": 1822,
    }
    m[METHOD_2] |= {"kinetic_energy_integral": 0.77, "tracking_error_rms": 1e-5}
    a = VERDICT["a"].judge(m, OURS)
    assert a.status == PARTLY and a.failed == ["M1 collides"]
    b = VERDICT["b"].judge(m, OURS)
    assert b.status == PARTLY
    assert len(b.failed) == 2 and "j5 1822" in b.evidence
    assert _judge("d", m) == FAILS
    assert _judge("e", m) == PARTLY


def _verdict_rows(md: str) -> dict[str, list[str]]:
    rows = re.findall(r"^\| \((\w)\) [^|]*\|(.*)\|$", md, flags=re.M)
    return {k: [c.strip() for c in cells.split("|")] for k, cells in rows}


def test_render_marks_flips_and_solver_disagreement() -> None:
    flip = Variant("x", "variant x", "a change", ddq_max=1.0)
    project = paper_world()
    flipped = copy.deepcopy(project)
    flipped[OURS]["kinetic_energy_integral"] = 2.0  # (d) no longer holds for ke-alm ...
    flipped[OURS_REFERENCE]["kinetic_energy_integral"] = 0.5  # ... but does for ke-qp
    for p in PLANNERS:
        for d in (project[p], flipped[p]):
            d |= {"planner": p, "cycles": 10, "q_min": [0.0] * 5, "q_max": [1.0] * 5}
    md = claims.render(
        [PROJECT, flip],
        {PROJECT.key: project, flip.key: flipped},
        wall_s=1.0,
        cycles=10,
        seed=0,
        workers=1,
    )
    rows = _verdict_rows(md)
    assert set(rows) == {c.key for c in CLAIMS}
    assert rows["a"] == ["**holds**", "**holds**"]
    assert rows["d"] == ["**holds**", "**does not hold** ⇄ (ke-qp: holds)"]
    assert "variant x: **does not hold** — flips it." in md


# ------------------------------------------------------------------------------ variants
def _shipped_urdf_digest() -> str:
    data = resources.files("planner").joinpath("robot/urdf/birm.urdf").read_bytes()
    return hashlib.sha256(data).hexdigest()


def test_variants_change_one_thing_and_leave_the_shipped_files_alone() -> None:
    before = _shipped_urdf_digest()
    base = build_scenario(PROJECT)
    assert base.urdf_text == default_urdf_text()
    built = {v.key: build_scenario(v) for v in ALL_VARIANTS}
    assert _shipped_urdf_digest() == before
    for key, sc in built.items():
        assert np.allclose(sc.model().fk(sc.q0), sc.path.waypoints[0], atol=1e-9), key
        assert f"# VARIANT (tests/reproduction) {key}:" in sc.source_text
    q5 = built["q5-90"].limits
    assert q5.q_max[4] == pytest.approx(math.pi / 2) and q5.q_min[4] == pytest.approx(-math.pi / 2)
    assert np.array_equal(q5.q_max[:4], base.limits.q_max[:4])
    assert np.allclose(built["acc-2.5deg"].limits.ddq_max, 2.5 * math.pi / 180)
    assert np.allclose(built["acc-0.25rad"].limits.ddq_max, 0.25)
    assert built["acc-0.25rad"].raw["path"] == base.raw["path"]


def test_end_effector_along_the_boom() -> None:
    sc = build_scenario(next(v for v in ALL_VARIANTS if v.key == "ee-along-boom"))
    assert "VARIANT (tests/reproduction)" in sc.urdf_text
    assert "ASSUMPTION (paper silent)" in sc.urdf_text  # the shipped header is kept
    model = RobotModel(sc.urdf_text)
    q = np.zeros(model.n)
    j4, j5 = (model.joint_placements(q)[i][1] for i in (3, 4))
    ee = model.fk(q)
    assert np.linalg.norm(ee - j5) == pytest.approx(0.3, abs=1e-9)
    # beyond joint 5 on the line through joints 4 and 5
    u = (j5 - j4) / np.linalg.norm(j5 - j4)
    assert np.allclose(ee, j5 + 0.3 * u, atol=1e-9)
    platform = next(s for s in model.collision_shapes if s.name == "platform")
    nominal = next(s for s in RobotModel().collision_shapes if s.name == "platform")
    assert platform.radius == nominal.radius
    assert np.allclose(platform.a, ee - j5, atol=1e-9)  # the platform sphere at the new EE
    assert sc.q0[4] == build_scenario(PROJECT).q0[4]  # joint 5 kept, joints 2-4 re-solved


def test_set_toml_key_replaces_inserts_and_refuses() -> None:
    text = builtin_scenario_text("bridge-i")
    out = set_toml_key(text, "limits", "ddq_max", [1.0] * 5)
    assert tomllib.loads(out)["limits"]["ddq_max"] == [1.0] * 5
    assert out.count("ddq_max =") == 1
    out = set_toml_key(out, "limits", "q_min", [-1.0] * 5)
    assert tomllib.loads(out)["limits"]["q_min"] == [-1.0] * 5
    assert "# Position and velocity limits come from the URDF" in out  # comments survive
    with pytest.raises(VariantError):
        set_toml_key(text, "no_such_table", "x", 1.0)
    with pytest.raises(VariantError):
        ee_along_boom_urdf(0.3, default_urdf_text().replace('name="platform"', 'name="cam"'))


# ------------------------------------------------------------------------------ a real run
def test_short_real_run_writes_the_table(tmp_path: Path) -> None:
    out = tmp_path / "RESULTS.md"
    out.write_text("previous\n")
    assert claims.main(["--variants", "nope", "-o", str(out)]) == 1
    assert out.read_text() == "previous\n"  # a failed run leaves the previous file intact
    # 2 s hold, then 1 s of the P1 -> P2 ramp: the arm moves, nobody reaches the bridge.
    assert claims.main(["--variants", "project", "--cycles", "150", "-o", str(out)]) == 0
    md = out.read_text()
    rows = _verdict_rows(md)
    assert set(rows) == {c.key for c in CLAIMS}
    assert all(len(cells) == 1 for cells in rows.values())
    # Far from the bridge no planner collides: (a) keeps only its first part.
    assert "Parts not met: “M1 collides”; “M2 collides”." in md
    assert rows["a"][0].startswith(f"**{PARTLY}**")
    assert "150 cycles" in md and "| project, Bridge-I | ke-alm |" in md
    assert not list(tmp_path.glob(".RESULTS.md.*"))


def _table_after(md: str, header: str) -> list[str]:
    lines = md.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(header))
    end = next((i for i in range(start, len(lines)) if not lines[i].startswith("|")), len(lines))
    return lines[start:end]


def test_readme_quotes_the_committed_verdict_table() -> None:
    root = Path(__file__).resolve().parents[2]
    results = (root / "tests/reproduction/RESULTS.md").read_text(encoding="utf-8")
    readme = (root / "README.md").read_text(encoding="utf-8")
    table = _table_after(results, "| claim |")
    assert len(table) == 2 + len(CLAIMS)
    assert _table_after(readme, "| claim |") == table, "re-quote RESULTS.md's table in README"
