"""Collision avoidance: the velocity dampers (17)–(20) of section III.C as rows of the QP.

`CollisionAvoidance.rows(model, kin, base_pose)` returns `ConstraintRows` G q̇ ≤ h, one row per
(robot shape, bridge member) pair in a fixed order (shapes × members), then the feature rows
within influence; for a pair with signed distance d < `influence` (metres, robot-base frame)

    G = −normalᵀ J_p(q),      h = δ (d − d_s) − normalᵀ v_obs

(`normal` from the obstacle to the robot, J_p the point Jacobian of the robot witness point, v_obs
the obstacle witness point's velocity from the platform's motion), h replaced by the braking
profile of planner/safety/damper.py when `ddq_max` is given; pairs beyond influence get the
all-zero row 0 ≤ δ (d − d_s). The records (`last`, `PairDistances`) hold every pair's distance
with its names, aligned with the rows. Prism bridges take the compiled path
(collision_kernel.py) and fall back to the numpy path here, which is its reference. The
guarantee: d ≥ d_s − Δt · SLACK_SPEED_M_S at every cycle. Derivation, signs, feature rows and
the guarantee's slack: docs/safety.md.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from planner.errors import ScenarioError
from planner.geometry.polytope import ConvexPolytope, GeometryError, PolytopeSet
from planner.geometry.polytope_distance import capsules_polytopes_distance, point_polytope_distance
from planner.jit import BoundKernel
from planner.robot.frames import pose_rotation_translation
from planner.robot.model import CollisionShape, Kinematics, RobotModel, SerialChain
from planner.safety import collision_kernel
from planner.safety.collision_setup import (
    DEFAULT_MAX_PLATFORM_SPEED,
    SafetyOptions,
    measured_shapes,
    route_members,
)
from planner.safety.damper import (
    DEFAULT_BRAKING_SHARE,
    DEFAULT_MIN_ACCEL,
    approach_speed_limit,
    normal_acceleration,
)
from planner.safety.kernel_inputs import DamperParams
from planner.safety.rows import ConstraintRows, PairDistances
from planner.world.bridge import BridgeMember
from planner.world.scenario import Scenario

FloatArray = NDArray[np.float64]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

SLACK_SPEED_M_S = 0.5
"""Relative speed (m/s) whose Δt multiple is the documented clearance slack below d_s."""

_NO_PROFILE = np.zeros(0)
"""ddq_max for the compiled path when the damper is the paper's δ (d − d_s) (no profile)."""


def clearance_floor(d_s: float, dt: float) -> float:
    """The smallest clearance the damper guarantees at a measured cycle (m): d_s − Δt·v_rel,max."""
    return d_s - dt * SLACK_SPEED_M_S


class CollisionAvoidance:
    """The damper rows (17)–(20) for one robot and one bridge (a `CycleConstraint`)."""

    def __init__(
        self,
        shapes: Sequence[CollisionShape],
        members: Sequence[BridgeMember] | Sequence[ConvexPolytope],
        d_s: float,
        delta: float,
        influence: float,
        dt: float,
        *,
        platform_feedforward: bool = True,
        record_all_pairs: bool = True,
        max_platform_speed: float = DEFAULT_MAX_PLATFORM_SPEED,
        method: str = "auto",
        ddq_max: Sequence[float] | FloatArray | None = None,
        braking_share: float = DEFAULT_BRAKING_SHARE,
        feature_rows: bool = False,
    ) -> None:
        if not shapes:
            raise ValueError("CollisionAvoidance needs at least one robot collision shape")
        if not members:
            raise ValueError("CollisionAvoidance needs at least one obstacle")
        if d_s < 0 or delta <= 0 or influence <= d_s or dt <= 0:
            raise ValueError(
                "need d_s ≥ 0, δ > 0, influence > d_s, Δt > 0;"
                f" got {d_s}, {delta}, {influence}, {dt}"
            )
        if method not in ("auto", "polytope-3d"):
            raise ValueError(f"method must be 'auto' or 'polytope-3d', got {method!r}")
        routes = route_members(members, method)
        polys = routes.polytopes
        self.shapes = list(shapes)
        self.polytopes = PolytopeSet(polys)
        self.member_names = tuple(p.name for p in polys)
        self.d_s = float(d_s)
        self.delta = float(delta)
        self.influence = float(influence)
        self.dt = float(dt)
        self.platform_feedforward = platform_feedforward
        self.record_all_pairs = record_all_pairs
        self.max_platform_speed = float(max_platform_speed)
        self.method = method
        self.ddq_max = None if ddq_max is None else np.asarray(ddq_max, dtype=float)
        self.braking_share = float(braking_share)
        if not 0.0 < self.braking_share <= 1.0:
            raise ValueError(f"braking_share must be in (0, 1], got {braking_share}")
        self._prism_cols = routes.prism_cols
        self._general_cols = routes.general_cols
        self._prisms = routes.prisms
        self._general = routes.general
        self._polys = polys
        self._prisms_in_order = routes.prisms_in_order
        self.feature_rows = bool(feature_rows)
        ms = measured_shapes(self.shapes, self.feature_rows)
        self._features = ms.features
        self._parent = ms.parent
        self._edges_only = ms.edges_only
        self._shape_names = ms.names
        self._a, self._b, self._radius, self._joint = ms.a, ms.b, ms.radius, ms.joint
        self._names_pts = [name for name in self._shape_names for _ in polys]
        self._n_pair_rows = len(self.shapes) * len(polys)
        self._row_names: dict[bytes, tuple[list[str], list[str]]] = {}
        """Record names of the row sets met so far, by their row indices."""
        self._names_obs = [p.name for _ in ms.names for p in polys]
        self._prev_pose: FloatArray | None = None
        """The platform pose (xyz + quat xyzw) of the last cycle, for v_obs."""
        self._chains: dict[int, SerialChain | None] = {}
        # the compiled path's inputs (planner/safety/collision_kernel.damper_cycle), and the
        # kernel called without retyping its constant tables every cycle
        self._damper_cycle = BoundKernel(collision_kernel.damper_cycle, (0, 1, 2, 8))
        self._kernel_shapes = ms.kernel()
        self._kernel_damper = DamperParams(
            d_s=self.d_s,
            delta=self.delta,
            influence=self.influence,
            dt=self.dt,
            max_platform_speed=self.max_platform_speed,
            braking_share=self.braking_share,
            min_accel=DEFAULT_MIN_ACCEL,
        )
        self._last: PairDistances | tuple[FloatArray, ...] | None = None
        self.queries = 0
        """Pair distance queries made so far (shapes × members per cycle; the features come out
        of the same searches in the 2-D reduction and are not counted)."""

    @property
    def measured_names(self) -> tuple[str, ...]:
        """The shapes, then the features with rows of their own (`<shape>@a`, `@b`, `@edge`)."""
        return self._shape_names

    @property
    def last(self) -> PairDistances | None:
        """The pair distances of the last `rows` call (None before the first, after `reset`, and
        after a compiled `ke-qp` cycle, which makes no `rows` call: planner/planners/
        ke_qp_compiled.py)."""
        raw = self._last
        if raw is None or isinstance(raw, PairDistances):
            return raw
        pairs = PairDistances(self._shape_names, self.member_names, *raw)
        self._last = pairs
        return pairs

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_scenario(cls, scenario: Scenario, model: RobotModel) -> CollisionAvoidance:
        """From a `planner.world.scenario.Scenario`: its bridge, `[safety]` settings and Δt.

        Optional `[safety]` keys read here: `platform_feedforward` (bool, default true),
        `record_all_pairs` (bool, default true), `max_platform_speed` (m/s, default 1.0),
        `braking_share` (κ of planner.safety.damper, default 0.1), `feature_rows` (bool, default
        true: rows for the capsules' end spheres and the members' nearest edges too). The
        scenario's joint acceleration limits make the damper acceleration-aware
        (planner.safety.damper).
        Validates the scenario's geometry (`check_scenario_geometry`).
        """
        raw = scenario.raw.get("safety", {}) if isinstance(scenario.raw, Mapping) else {}
        check_scenario_geometry(scenario, model)
        opt = SafetyOptions.from_raw(raw)
        return cls(
            model.collision_shapes,
            scenario.bridge,
            scenario.safety.d_s,
            scenario.safety.delta,
            scenario.safety.influence,
            scenario.dt,
            platform_feedforward=opt.platform_feedforward,
            record_all_pairs=opt.record_all_pairs,
            max_platform_speed=opt.max_platform_speed,
            ddq_max=scenario.limits.ddq_max,
            braking_share=opt.braking_share,
            feature_rows=opt.feature_rows,
        )

    def reset(self) -> None:
        """Forget the previous platform pose (a new run)."""
        self._prev_pose = None
        self._last = None

    # ------------------------------------------------------------------ measuring
    def shape_segments(self, model: RobotModel) -> tuple[FloatArray, FloatArray]:
        """Axis end points (S, 3) each in the base frame of every measured shape (the robot's
        shapes, then their features, `measured_names`), after `model.kinematics(q)`."""
        oMi = model.data.oMi
        R = np.array([oMi[int(j) + 1].rotation for j in self._joint])
        p = np.array([oMi[int(j) + 1].translation for j in self._joint])
        A = np.einsum("sij,sj->si", R, self._a) + p
        B = np.einsum("sij,sj->si", R, self._b) + p
        return A, B

    def measure(self, model: RobotModel, base_pose: FloatArray) -> PairDistances:
        """All pair distances for the configuration of the last `model.kinematics(q)` call,
        in the robot-base frame.

        Prism members: the capsules are moved into the world frame (2 points each, the inverse of
        moving the bridge into the base frame) and measured in the bridge's cross-section; the
        results come back to the base frame by the same rigid transform. General members: the
        cached polytopes are moved into the base frame (`PolytopeSet.transformed_features_only`,
        no new hull) and measured by planner.geometry.polytope_distance.
        """
        R, p = pose_rotation_translation(np.asarray(base_pose, dtype=float))
        A, B = self.shape_segments(model)
        S, P = A.shape[0], len(self._polys)
        self.queries += self._n_pair_rows
        if self._prisms is not None and self._general is None and self._prisms_in_order:
            r = self._prisms.capsules_distance_base(A, B, self._radius, R, p, self._edges_only)
            return self._unmeasured_features(
                PairDistances(
                    self._shape_names,
                    self.member_names,
                    r.distance,
                    r.normal,
                    r.segment_point,
                    r.polytope_point,
                )
            )
        dist = np.empty((S, P))
        normal = np.empty((S, P, 3))
        rpt = np.empty((S, P, 3))
        opt = np.empty((S, P, 3))
        if self._prisms is not None:
            r = self._prisms.capsules_distance_base(A, B, self._radius, R, p, self._edges_only)
            cols = self._prism_cols
            dist[:, cols] = r.distance
            normal[:, cols] = r.normal
            rpt[:, cols] = r.segment_point
            opt[:, cols] = r.polytope_point
        if self._general is not None:
            polys = self._general.transformed_features_only(R.T, -(R.T @ p))
            g = capsules_polytopes_distance(A, B, self._radius, polys)
            cols = self._general_cols
            dist[:, cols] = g.distance
            normal[:, cols] = g.normal
            rpt[:, cols] = g.segment_point
            opt[:, cols] = g.polytope_point
        return self._unmeasured_features(
            PairDistances(self._shape_names, self.member_names, dist, normal, rpt, opt)
        )

    def _unmeasured_features(self, pairs: PairDistances) -> PairDistances:
        """As the compiled path, which does not measure them: the features of a pair beyond
        influence, and those at the pair's own nearest point (the class holding its minimum, or
        one tied with it at the same point: their row would be the pair's own), get distance inf
        and vectors 0. Modifies `pairs`' (fresh) arrays."""
        S0 = len(self.shapes)
        if pairs.distance.shape[0] == S0:
            return pairs
        d, up = pairs.distance, self._parent[S0:]
        tol = collision_kernel.SAME_WITNESS_TOL
        same = (np.abs(d[S0:] - d[up]) <= tol) & np.all(
            np.abs(pairs.robot_point[S0:] - pairs.robot_point[up]) <= tol, axis=-1
        )
        drop = same | ~(d[up] < self.influence)
        d[S0:][drop] = np.inf
        for arr in (pairs.normal, pairs.robot_point, pairs.obstacle_point):
            arr[S0:][drop] = 0.0
        return pairs

    def _obstacle_velocity(
        self, pose: FloatArray, R: FloatArray, p: FloatArray, points: FloatArray
    ) -> FloatArray | None:
        """Base-frame velocity (…, 3) of base-frame points fixed in the world, by a backward
        difference of the platform pose; None (zero) on the first cycle, when the platform
        did not move, or after a jump."""
        prev = self._prev_pose
        self._prev_pose = pose.copy()
        if prev is None or not self.platform_feedforward:
            return None
        R0, p0 = pose_rotation_translation(prev)
        if np.array_equal(p, p0) and np.array_equal(R, R0):
            return None
        lin = float(np.linalg.norm(p - p0)) / self.dt
        ang = float(np.arccos(np.clip(0.5 * (np.trace(R0.T @ R) - 1.0), -1.0, 1.0))) / self.dt
        if lin > self.max_platform_speed or ang > self.max_platform_speed:
            return None
        world = points @ R.T + p
        before = (world - p0) @ R0  # R0ᵀ (x − p0), row-wise
        return np.asarray((points - before) / self.dt)

    # ------------------------------------------------------------------ the rows
    def rows(self, model: RobotModel, kin: Kinematics, base_pose: FloatArray) -> ConstraintRows:
        """Damper rows for the state of `kin` (the model was just evaluated at kin.q)."""
        pose = np.asarray(base_pose, dtype=float)
        fast = self._compiled_rows(model, kin.q, pose)
        if fast is not None:
            return fast
        return self._numpy_rows(model, pose)

    def _chain(self, model: RobotModel) -> SerialChain | None:
        key = id(model)
        if key not in self._chains:
            self._chains[key] = model.serial_chain()
        return self._chains[key]

    def _compiled_rows(
        self, model: RobotModel, q: FloatArray, pose: FloatArray
    ) -> ConstraintRows | None:
        """planner/safety/collision_kernel.py for prism bridges; None when it cannot answer (a
        general
        polytope, an unsupported joint, a pair past a prism's end or meeting a prism)."""
        prisms = self._prisms
        if prisms is None or self._general is not None or not self._prisms_in_order:
            return None
        chain = self._chain(model)
        if chain is None:
            return None
        prev = self._prev_pose
        out = self._damper_cycle(
            q,
            pose,
            pose if prev is None else prev,
            bool(prev is not None and self.platform_feedforward),
            chain.arrays,
            self._kernel_shapes,
            prisms.tables,
            self._kernel_damper,
            _NO_PROFILE if self.ddq_max is None else self.ddq_max,
            self._n_pair_rows if self.record_all_pairs else 0,
        )
        status, dist, normal, rpt, opt, idx, G, h, d, min_clr, _ = out
        if status != collision_kernel.OK:
            return None
        self.queries += self._n_pair_rows
        self._prev_pose = pose.copy()
        self._last = (dist, normal, rpt, opt)  # made a PairDistances when asked for
        return self._rows_named(idx, G, h, d, float(min_clr))

    def _numpy_rows(self, model: RobotModel, base_pose: FloatArray) -> ConstraintRows:
        """The general path: joint placements and Jacobians from the model's data."""
        pairs = self.measure(model, base_pose)
        self._last = pairs
        R, p = pose_rotation_translation(np.asarray(base_pose, dtype=float))
        S, P = pairs.distance.shape
        dist = pairs.distance
        near = dist < self.influence
        n = model.n
        G = np.zeros((S, P, n))
        h = self.delta * (dist - self.d_s)
        v_obs = self._obstacle_velocity(base_pose, R, p, pairs.obstacle_point)
        if near.any():
            # joint Jacobians (LOCAL_WORLD_ALIGNED) and origins of each shape's joint
            J6 = np.empty((S, 6, n))
            origin = np.empty((S, 1, 3))
            for i, j in enumerate(self._joint):
                J6[i] = pin.getJointJacobian(model.model, model.data, int(j) + 1, _LWA)
                origin[i, 0] = model.data.oMi[int(j) + 1].translation
            nrm = pairs.normal
            r = pairs.robot_point - origin
            # nᵀ J_p with J_p = J_v − [r]× J_ω, r = p − o:  nᵀ(ω × r) = ωᵀ(r × n)
            rxn = np.empty_like(r)
            rxn[..., 0] = r[..., 1] * nrm[..., 2] - r[..., 2] * nrm[..., 1]
            rxn[..., 1] = r[..., 2] * nrm[..., 0] - r[..., 0] * nrm[..., 2]
            rxn[..., 2] = r[..., 0] * nrm[..., 1] - r[..., 1] * nrm[..., 0]
            G = -(
                np.einsum("spk,skn->spn", nrm, J6[:, :3])
                + np.einsum("spk,skn->spn", rxn, J6[:, 3:])
            )
            G[~near] = 0.0
            if self.ddq_max is not None:
                # acceleration-aware profile (planner.safety.damper): the approach speed the row
                # allows
                # never asks the arm to brake faster than κ a_n
                a = self.braking_share * normal_acceleration(G, self.ddq_max)
                gap = np.where(near, dist - self.d_s, 0.0)  # inf: a feature not measured
                h = np.where(near, approach_speed_limit(gap, self.delta, a), h)
        if v_obs is not None:
            h -= np.where(near, np.einsum("spk,spk->sp", pairs.normal, v_obs), 0.0)
        G2 = G.reshape(S * P, n)
        h2 = h.reshape(-1)
        return self._emit(G2, h2, dist.reshape(-1).copy(), pairs.min_clearance)

    def _emit(self, G: FloatArray, h: FloatArray, d: FloatArray, min_clr: float) -> ConstraintRows:
        """The rows given to the solver and the record: every (shape, member) pair with
        `record_all_pairs` (else those within influence), and the feature rows within influence
        (beyond it they are all-zero rows, and the pair's own row already records the distance)."""
        n_fixed = self._n_pair_rows if self.record_all_pairs else 0
        idx, Gs, hs, ds = collision_kernel.select_rows(G, h, d, self.influence, n_fixed)
        return self._rows_named(idx, Gs, hs, ds, min_clr)

    def _rows_named(
        self, idx: NDArray[np.int64], G: FloatArray, h: FloatArray, d: FloatArray, min_clr: float
    ) -> ConstraintRows:
        """The kept rows `idx` with their record names (cached by row set)."""
        key = idx.tobytes()
        names = self._row_names.get(key)
        if names is None:
            if len(self._row_names) > 4096:  # a bound on memory; the sets seen repeat a lot
                self._row_names.clear()
            names = (
                [self._names_pts[i] for i in idx.tolist()],
                [self._names_obs[i] for i in idx.tolist()],
            )
            self._row_names[key] = names
        return ConstraintRows(G, h, d, list(names[0]), list(names[1]), min_clr)


# ---------------------------------------------------------------------- scenario checks


def _ee_radius(model: RobotModel) -> float:
    """Radius of the robot shape that holds the end effector (0 when none does)."""
    x_home = model.fk(np.zeros(model.n))
    best = 0.0
    for s in model.collision_shapes:
        R, p = model.joint_placements(np.zeros(model.n))[s.joint_index]
        a, b = R @ s.a + p, R @ s.b + p
        u = b - a
        t = 0.0 if not u.any() else float(np.clip((x_home - a) @ u / (u @ u), 0.0, 1.0))
        if np.linalg.norm(a + t * u - x_home) <= s.radius:
            best = max(best, s.radius)
    return best


def check_scenario_geometry(scenario: Scenario, model: RobotModel | None = None) -> None:
    """Raise ScenarioError naming the key when the bridge or the path cannot be made safe:
    a degenerate member (`bridge.<name>`), the platform-pose-free path passing within d_s
    (plus the end-effector shape's radius) of a member (`path.waypoints[i]` for a waypoint,
    `path.segment[i]` for the straight segment after it), or an initial configuration within
    d_s of the bridge (`robot.q0`)."""
    model = model or scenario.model()
    d_s = float(scenario.safety.d_s)
    polys = []
    for m in scenario.bridge:
        try:
            poly = ConvexPolytope(m.name, m.vertices)
            poly.validate_solid()
        except GeometryError as exc:
            raise ScenarioError(f"bridge.{m.name}", exc.problem) from exc
        polys.append(poly)
    if not polys:
        return
    need = d_s + _ee_radius(model)
    W = np.asarray(scenario.path.waypoints, dtype=float)
    for i, w in enumerate(W):
        for poly in polys:
            d = point_polytope_distance(w, poly).distance
            if d < need:
                where = "inside" if d < 0 else f"{d:.3f} m from"
                raise ScenarioError(
                    f"path.waypoints[{i}]",
                    f"{w.tolist()} lies {where} bridge member '{poly.name}'"
                    f" (needs ≥ d_s + end-effector radius = {need:.3f} m)",
                )
    pset = PolytopeSet(polys)
    if len(W) > 1:
        res = capsules_polytopes_distance(W[:-1], W[1:], 0.0, pset)
        si, sj = np.unravel_index(int(np.argmin(res.distance)), res.distance.shape)
        i, j = int(si), int(sj)
        if res.distance[i, j] < need:
            raise ScenarioError(
                f"path.segment[{i}]",
                f"the straight path from waypoint {i} to {i + 1} passes"
                f" {res.distance[i, j]:.3f} m from bridge member '{pset.names[j]}'"
                f" (needs ≥ {need:.3f} m)",
            )
    model.kinematics(np.asarray(scenario.q0, dtype=float))
    ca = CollisionAvoidance(
        model.collision_shapes,
        polys,
        d_s,
        scenario.safety.delta,
        scenario.safety.influence,
        scenario.dt,
    )
    pairs = ca.measure(model, np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]))
    shape, member, dist = pairs.closest_pair()
    if dist < d_s:
        raise ScenarioError(
            "robot.q0",
            f"initial configuration puts '{shape}' {dist:.3f} m from bridge member '{member}'"
            f" (needs ≥ d_s = {d_s} m)",
        )
