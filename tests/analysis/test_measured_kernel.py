"""The compiled measured columns of the cycles table (birm_logs/analysis/measured_columns.py:
kinetic energy, tracking error, clearance) equal the analysis's own per-chunk series
(`measured_reference`: pinocchio per cycle, the vectorised exact distances) to 1e-12, on the
sample logs, on random states of every obstacle kind (boxes, flat polygons, segments, points;
penetrating and clear), and for robots other than the BIRM; what the compiled loop cannot take
goes the reference way."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest

import birm_logs
import birm_logs.testing
from birm_logs.analysis.clearance import PRUNE_SLACK, clearance_pairs, shape_segments_world
from birm_logs.analysis.cycle_table import measured_reference
from birm_logs.analysis.logged_model import LoggedModel, logged_model
from birm_logs.analysis.measured_columns import (
    kernel_columns,
    kernel_model,
    measured_columns,
    obstacle_balls,
)
from birm_logs.analysis.series import iter_series, state_ok, tracking
from birm_logs.io import log_reader
from planner.errors import PlannerError
from planner.robot.chain_frames import chain_frames
from planner.robot.model import RobotModel

ROOT = Path(__file__).resolve().parents[2]
SAMPLES = sorted(p for p in (ROOT / "sample_logs").glob("*.mcap") if "truncated" not in p.name)
ANY_ROBOT = ROOT / "tests" / "any_robot"
TOL = 1e-12


def assert_same(fast: dict[str, np.ndarray], ref: dict[str, np.ndarray]) -> None:
    assert fast.keys() == ref.keys()
    for name, want in ref.items():
        got = fast[name]
        assert got.shape == want.shape, name
        # the same cycles are null in the table (undefined, nothing to measure, overflow)
        np.testing.assert_array_equal(np.isfinite(got), np.isfinite(want), err_msg=name)
        ok = np.isfinite(want)
        err = np.abs(got[ok] - want[ok]) / np.maximum(1.0, np.abs(want[ok]))
        assert err.size == 0 or err.max() <= TOL, (name, float(err.max()))


@pytest.mark.parametrize("log", SAMPLES, ids=lambda p: p.name)
def test_sample_logs_read_the_reference_values(log: Path) -> None:
    table = log_reader.read_cycles_arrow(log)
    lm = logged_model(birm_logs.read_run(log))
    fast = measured_columns(lm, table)
    assert fast is not None
    assert_same(fast, measured_reference(lm, table))
    # and that is what the users' table carries
    full = birm_logs.read_cycles_arrow(log)
    np.testing.assert_array_equal(
        full.column("kinetic_energy").to_numpy(zero_copy_only=False),
        np.where(np.isfinite(fast["kinetic_energy"]), fast["kinetic_energy"], np.nan),
    )


def _random_table(lm: LoggedModel, n: int, seed: int, spread: float) -> pa.Table:
    """States all over (and past) the joint range, a moving platform, reference targets, a few
    NaN rows and an index gap: every branch of the clearance and the tracking error."""
    rng = np.random.default_rng(seed)
    lo, hi = np.asarray(lm.limits.q_min), np.asarray(lm.limits.q_max)
    mid, half = (lo + hi) / 2, (hi - lo) / 2 * 1.2
    q = mid + rng.uniform(-1, 1, (n, lm.n)) * half
    dq = rng.normal(0, 0.5, (n, lm.n))
    quat = rng.normal(0, 1, (n, 4))
    quat[:, :3] *= 0.1
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    pose = np.column_stack([rng.normal(0, spread, (n, 3)), quat])
    x_ref = rng.normal(0, 1, (n, 3))
    t = np.arange(n) * lm.dt
    index = np.arange(n, dtype=np.uint64)
    index[n // 2 :] += 3  # a gap
    q[7, 2] = np.nan
    dq[11, 0] = np.inf
    x_ref[20] = np.nan
    cols: dict[str, object] = {"t": t, "index": index}
    for i in range(lm.n):
        cols[f"q_{i}"] = q[:, i]
        cols[f"dq_{i}"] = dq[:, i]
    for i in range(3):
        cols[f"x_ref_{i}"] = x_ref[:, i]
    for i in range(7):
        cols[f"base_pose_{i}"] = pose[:, i]
    return pa.table(cols)


def _bridge_model() -> LoggedModel:
    return logged_model(birm_logs.read_run(ROOT / "sample_logs" / "bridge-i.ke-qp.mcap"))


def _with_obstacles(lm: LoggedModel, obstacles: list[dict[str, object]]) -> LoggedModel:
    return logged_model(dataclasses.replace(lm.info, obstacles=obstacles))


DEGENERATE = [
    {"name": "segment", "vertices": [[0.2, -0.3, 0.4], [0.5, 0.4, 0.6]]},
    {"name": "point", "vertices": [[0.3, 0.1, 0.5]]},
    {"name": "triangle", "vertices": [[0.0, 0.0, 0.3], [0.6, 0.0, 0.3], [0.0, 0.6, 0.5]]},
]


@pytest.mark.parametrize(
    ("obstacles", "spread"),
    [(None, 0.3), (DEGENERATE, 0.2), ("synthetic", 0.5)],
    ids=["bridge-i boxes", "segment, point, triangle", "synthetic triangles"],
)
def test_random_states_read_the_reference_values(obstacles: object, spread: float) -> None:
    lm = _bridge_model()
    if obstacles == "synthetic":
        lm = _with_obstacles(lm, birm_logs.testing.synthetic_run_info().obstacles)
    elif obstacles is not None:
        lm = _with_obstacles(lm, obstacles)  # type: ignore[arg-type]
    table = _random_table(lm, 1500, seed=3, spread=spread)
    fast = measured_columns(lm, table)
    assert fast is not None
    assert_same(fast, measured_reference(lm, table))
    # the pruned minimum is the minimum over every pair, computed exhaustively
    s, _ = next(iter_series(lm, [table.to_pandas()]))
    ok = s.valid
    every = clearance_pairs(lm, s.joint_H[ok], s.pose[ok]).reshape(int(ok.sum()), -1).min(axis=1)
    np.testing.assert_allclose(fast["clearance"][ok], every, rtol=0, atol=TOL)
    assert (every < 0).any() and (every > 0).any()  # penetrating and clear cycles both seen


def _clearance(lm: LoggedModel, table: pa.Table, slack: float) -> np.ndarray:
    """The compiled loop's clearance column, pruning with ``slack`` (inf: no pair pruned)."""
    km = kernel_model(lm)
    assert km is not None
    out = kernel_columns(km, lm.n, lm.dt, table, slack)
    assert out is not None
    return out["clearance"]


@pytest.mark.parametrize(
    "obstacles", [None, DEGENERATE, "synthetic"], ids=["boxes", "degenerate", "triangles"]
)
def test_the_pruned_minimum_is_the_exhaustive_one_bit_for_bit(obstacles: object) -> None:
    """The lower bounds (facet planes; a ball about an obstacle that is no solid) only skip
    pairs that cannot be the minimum: the column equals the minimum of every pair's exact
    distance computed by the same function, bit for bit, and no bound exceeds its pair's
    distance."""
    lm = _bridge_model()
    if obstacles == "synthetic":
        lm = _with_obstacles(lm, birm_logs.testing.synthetic_run_info().obstacles)
    elif obstacles is not None:
        lm = _with_obstacles(lm, obstacles)  # type: ignore[arg-type]
    table = _random_table(lm, 1500, seed=5, spread=0.3)
    pruned = _clearance(lm, table, PRUNE_SLACK)
    np.testing.assert_array_equal(pruned, _clearance(lm, table, np.inf))
    # the balls' bounds against every pair's exact distance
    assert lm.obstacles is not None
    s, _ = next(iter_series(lm, [table.to_pandas()]))
    ok = s.valid
    A, B = shape_segments_world(lm, s.joint_H[ok], s.pose[ok])
    exact = clearance_pairs(lm, s.joint_H[ok], s.pose[ok])  # (N, S, P)
    centres, radii = obstacle_balls(lm.obstacles.polytopes)
    u = B - A
    for k in range(len(radii)):
        w = centres[k] - A
        uu = (u * u).sum(axis=-1)
        t = np.clip((w * u).sum(axis=-1) / np.where(uu > 0, uu, 1.0), 0.0, 1.0)
        ball = np.linalg.norm(w - t[..., None] * u, axis=-1) - radii[k] - lm.shape_radius
        assert (ball <= exact[:, :, k] + 1e-12).all()


def test_a_robot_without_obstacles_reads_the_reference_values() -> None:
    for n in (3, 7):
        urdf = (ANY_ROBOT / f"arm{n}.urdf").read_text(encoding="utf-8")
        model = RobotModel(urdf)
        q_lo, q_hi, dq_max = model.urdf_limits()
        limits = {
            "q_min": q_lo.tolist(),
            "q_max": q_hi.tolist(),
            "dq_max": dq_max.tolist(),
            "ddq_max": (4.0 * dq_max).tolist(),
        }
        lm = logged_model(birm_logs.RunInfo(urdf=urdf, dt=0.01, limits=limits))
        table = _random_table(lm, 400, seed=n, spread=0.0)
        fast = measured_columns(lm, table)
        assert fast is not None
        assert_same(fast, measured_reference(lm, table))
        assert np.isinf(fast["clearance"][np.isfinite(fast["kinetic_energy"])]).all()


def _set(table: pa.Table, name: str, row: int, value: float) -> pa.Table:
    a = table.column(name).to_numpy().copy()
    a[row] = value
    return table.set_column(table.schema.get_field_index(name), name, pa.array(a))


@pytest.mark.parametrize("sign", [1.0, -1.0])
@pytest.mark.parametrize("axis", [0, 1, 2])
@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_geometry_that_is_not_finite_goes_the_reference_way(axis: int, sign: float) -> None:
    """A finite state whose capsule ends overflow (the prism joint at 1e308 m on a platform at
    ±1.79e308 m): the compiled loop hands it to the reference, which refuses it; where the ends
    stay finite both give the same values."""
    lm = _bridge_model()
    chain = lm.robot.serial_chain()
    assert chain is not None
    prismatic = int(np.flatnonzero(chain.prismatic)[0])
    table = _random_table(lm, 50, seed=1, spread=0.1)
    table = _set(table, f"q_{prismatic}", 5, 1e308)
    table = _set(table, f"base_pose_{axis}", 5, sign * 1.79e308)
    for i, v in zip(range(3, 7), (0.0, 0.0, 0.0, 1.0), strict=True):
        table = _set(table, f"base_pose_{i}", 5, v)
    fast = measured_columns(lm, table)
    try:
        ref = measured_reference(lm, table)
    except PlannerError:
        assert fast is None
        return
    assert fast is not None
    assert_same(fast, ref)


def test_the_tracking_error_is_numpys_to_the_bit() -> None:
    """The compiled loop's tracking error is `series.tracking` of the same end-effector
    positions (the chain's FK), bit for bit: the same sums in numpy's order (its einsum's
    lanes, the norm's), on random states with NaN rows, gaps and a platform left unset."""
    lm = _bridge_model()
    km = kernel_model(lm)
    assert km is not None
    table = _random_table(lm, 1500, seed=9, spread=0.3)
    for i in range(7):
        table = _set(table, f"base_pose_{i}", 30, np.nan)  # no platform pose: the origin
    _, raw = next(iter_series(lm, [table.to_pandas()]))
    valid = state_ok(raw)
    x_base = np.full((len(raw), 3), np.nan)
    e = [float(v) for v in km.ee_p]
    for k in np.flatnonzero(valid):
        R, p = chain_frames(raw.q[k], *km.chain[:5])
        Re, pe = R[km.ee_joint].tolist(), p[km.ee_joint].tolist()
        x_base[k] = [Re[i][0] * e[0] + Re[i][1] * e[1] + Re[i][2] * e[2] + pe[i] for i in range(3)]
    _, _, want = tracking(raw, None, valid, x_base, lm.dt)
    got = kernel_columns(km, lm.n, lm.dt, table)
    assert got is not None
    assert np.isfinite(want).sum() > 1000
    assert got["tracking_error"].tobytes() == want.tobytes()
