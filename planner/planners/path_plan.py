"""The path layer of `ke-plan`: a kinetic-energy plan over the whole remaining known reference.

The paper's cycle minimises kinetic energy one 20 ms step at a time. On Bridge-I that hands
every end-effector motion to the nearly massless joint 5, which the literal acceleration limit
cannot turn around in time; it winds to −π where the edge beam makes the cycle's QP infeasible
(../shared/prototypes/lookahead-ke). Looking at the whole path avoids the trap.

Grid: node 0 is the state the plan starts from (t₀, q₀, q̇₀); nodes j = 1..N lie at t₀ + j h,
the last one at or after the path's end. The velocity is piecewise linear between nodes, so the
trapezoidal sum q_j = q_{j−1} + h/2 (v_{j−1} + v_j) is the exact position and the acceleration
is constant on each interval.

    minimise    Σ_j h · ½ v_jᵀ M(q_j) v_j                           (∫K, J·s)
    subject to  q_j = q_{j−1} + h/2 (v_{j−1} + v_j)                 (exact, hard)
                |v_j| ≤ s_v q̇_max,  |v_j − v_{j−1}| ≤ s_a q̈_max h   (hard)
                q_min + m ≤ q_j ≤ q_max − m                          (hard)
                x(q_j) = x_ref(t_j)                                  (soft)
                d_k(q_j) ≥ d_margin for every pair k nearer than row_distance   (soft)

The task is imposed on positions at the nodes: it is J q̇ = ẋ_ref integrated, which on a 2 s
grid does not drift the way a velocity equality would. s_v, s_a < 1 derate the limits so the
cycle layer keeps headroom for its feedback (the servo's lag is taken care of by the cycle's
command-anchored acceleration band, planner/bounds.py). Soft constraints carry an exact (L1)
penalty through slack variables (the task a stiff least-squares one, see `task_weight`), so
every QP is feasible.

SQP: each step linearises x, d and freezes M at the iterate (q̄, v̄), solves the QP
(planner/planners/horizon_qp.py; positions eliminated, q = q₀ + h/2 v₀ + S v) inside a trust
region |q_j − q̄_j| ≤ Δ, then backtracks along the step on the merit function
φ = ∫K + w Σ‖x(q_j) − x_ref‖² + ρ_d Σ_j max(0, d_margin − min_k d_k(q_j)).
The iterate always meets the linear hard constraints (a warm start is first projected onto
them), so the line search stays feasible.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.planners.plan_tracking_kernel import plan_sample
from planner.qp.horizon import (
    DEFAULT_SOLVER,
    INFINITY,
    HorizonQP,
    HorizonSolveError,
    solve_horizon_qp,
)
from planner.robot.frames import pose_rotation_translation
from planner.robot.model import JointLimits, RobotModel
from planner.robot.platform_motion import ZERO_RATE, predicted_pose
from planner.safety.collision import CollisionAvoidance

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class PathPlanSettings:
    """The path layer's settings (the `[planner.ke-plan]`-style keys of `ke-plan`)."""

    node_spacing_s: float = 2.0
    """h (s). 2 s resolves Bridge-I's 30 s segments and keeps the whole path at ~63 nodes."""
    velocity_share: float = 0.95
    """s_v: share of q̇_max the plan may use."""
    accel_share: float = 0.9
    """s_a: share of q̈_max the plan may use; the rest is the cycle layer's feedback headroom."""
    position_margin: float = 0.02
    """m (rad; m for a prismatic joint): the plan keeps this far inside the position limits."""
    collision_margin_m: float = 0.08
    """d_margin: the plan keeps every robot shape this far from the bridge (above the cycle's
    d_s = 0.05 m, so the cycle's dampers are not what shapes the path)."""
    row_distance_m: float = 0.6
    """Pairs nearer than this at a node get a linearised collision row."""
    task_weight: float = 1.0e6
    """w (J·s/m²): the node position error costs w ‖x(q_j) − x_ref(t_j)‖² (a least-squares
    soft constraint: an L1 exact penalty on 3N task slacks made each QP 5–30 s, measured)."""
    collision_penalty: float = 1.0e3
    """ρ_d (J·s per m below d_margin at a node, L1: an exact penalty through one slack per
    node, shared by the node's rows)."""
    collision_slack_weight: float = 1.0e6
    """A quadratic term on the same slacks (J·s/m²), for a strictly convex QP; zero at a plan
    that keeps the margin, so the penalty stays exact."""
    trust_radius: float = 0.2
    """Δ at the start (rad; m for a prismatic joint), per joint and node."""
    trust_radius_min: float = 1.0e-4
    trust_radius_max: float = 0.8
    max_iterations: int = 60
    tolerance: float = 1.0e-5
    """Stop when the QP predicts a merit decrease below tolerance × (1 + φ)."""
    armijo: float = 1.0e-4
    """Sufficient-decrease share of the predicted decrease in the line search."""
    line_search_steps: int = 4
    """Step lengths tried: 1, ½, ¼, ⅛ before the step is rejected."""
    regularisation: float = 1.0e-9
    """Added to the Hessian's diagonal (joint 5's M entry is 8e-4): strict convexity."""
    qp_solver: str = DEFAULT_SOLVER
    qp_tolerance: float = 1.0e-9

    @classmethod
    def from_settings(cls, overrides: dict[str, Any]) -> PathPlanSettings:
        """Settings from `overrides` (keys as the fields; used keys are removed)."""
        known = {k: overrides.pop(k) for k in list(overrides) if k in cls.__dataclass_fields__}
        return replace(cls(), **known)

    def as_dict(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


@dataclass(frozen=True)
class PathPlan:
    """A plan: node times t₀ + j h, positions and velocities (node 0 = the start)."""

    t0: float
    h: float
    q: FloatArray
    """(N + 1, n) node positions (rad; m for a prismatic joint)."""
    v: FloatArray
    """(N + 1, n) node velocities."""
    base_pose: FloatArray
    """The platform pose the plan assumed (world frame, xyz + quat xyzw)."""
    kinetic_energy_integral: float
    """Σ_j h ½ v_jᵀ M(q_j) v_j (J·s) of the plan."""
    task_error_max_m: float
    """Largest node position error ‖x(q_j) − x_ref(t_j)‖ (m)."""
    task_error_m: FloatArray
    """(N + 1,) node position errors (m); node 0, the start, is not planned (0)."""
    clearance_min_m: float
    """Smallest robot↔bridge distance over the nodes (m)."""
    iterations: int
    solve_time_s: float
    converged: bool
    version: int = 0
    """Set by whoever publishes the plan (the re-planner counts them)."""
    base_rate: FloatArray = field(default_factory=lambda: ZERO_RATE)
    """The platform's rate [ṗ; ω] (world frame) measured when the plan was made."""
    prediction_s: float = 0.0
    """How long (s) after t₀ the plan assumed the platform keeps `base_rate`; it holds the pose
    reached then."""

    @property
    def t_end(self) -> float:
        return self.t0 + self.h * (self.q.shape[0] - 1)

    def pose_at(self, t: float) -> FloatArray:
        """The platform pose the plan assumed at time t."""
        tau = min(max(t - self.t0, 0.0), self.prediction_s)
        return predicted_pose(self.base_pose, self.base_rate, tau)

    def sample(self, t: float) -> tuple[FloatArray, FloatArray]:
        """(v(t), q(t)): linear velocity and its exact integral between nodes, held outside
        (compiled: plan_tracking_kernel.plan_sample)."""
        return plan_sample(self.q, self.v, self.t0, self.h, float(t))


@dataclass
class _Eval:
    """The nonlinear functions at an iterate, per node j = 1..N."""

    x_err: FloatArray  # (N, 3) x(q_j) − x_ref(t_j), base frame
    J: FloatArray  # (N, 3, n)
    M: FloatArray  # (N, n, n)
    rows_G: list[FloatArray] = field(default_factory=list)  # per node (r_j, n), −∇d
    rows_d: list[FloatArray] = field(default_factory=list)  # per node (r_j,)
    clearance: float = math.inf
    merit: float = 0.0
    kinetic: float = 0.0


class PathPlanner:
    """Plans the whole remaining path for one scenario. Owns its model and collision instance
    (a background re-planner thread uses its own PathPlanner: pinocchio data is not shared)."""

    def __init__(
        self,
        model: RobotModel,
        limits: JointLimits,
        path: Any,
        collision: CollisionAvoidance,
        settings: PathPlanSettings | None = None,
    ) -> None:
        self.model = model
        self.limits = limits
        self.path = path
        self.collision = collision
        self.settings = settings or PathPlanSettings()
        self.n = model.n

    @classmethod
    def from_scenario(cls, scenario: Any, settings: PathPlanSettings | None = None) -> PathPlanner:
        s = settings or PathPlanSettings()
        model = scenario.model()
        collision = CollisionAvoidance(
            model.collision_shapes,
            scenario.bridge,
            0.0,
            1.0,
            s.row_distance_m,
            scenario.dt,
            platform_feedforward=False,
            record_all_pairs=True,
            feature_rows=True,
        )
        return cls(model, scenario.limits, scenario.path, collision, s)

    # -- grid ------------------------------------------------------------------------
    def _grid(self, t0: float) -> int:
        remaining = max(self.path.duration - t0, 0.0)
        return max(1, math.ceil(remaining / self.settings.node_spacing_s - 1e-9))

    def _references(self, t0: float, poses: list[FloatArray]) -> FloatArray:
        """x_ref(t_j) in the base frame of the pose assumed at node j."""
        h = self.settings.node_spacing_s
        out = np.empty((len(poses), 3))
        for j, pose in enumerate(poses):
            R, p = pose_rotation_translation(pose)
            x, _ = self.path.sample(t0 + (j + 1) * h)
            out[j] = R.T @ (x - p)
        return out

    def _integration(self, N: int) -> FloatArray:
        """S with q_{1..N} = q₀ + h/2 v₀ + S v_{1..N} (the trapezoidal sum), (nN, nN)."""
        h = self.settings.node_spacing_s
        L = np.tril(np.full((N, N), h), -1) + np.eye(N) * (0.5 * h)
        return np.asarray(np.kron(L, np.eye(self.n)), dtype=float)

    def _project(self, q0: FloatArray, v0: FloatArray, V: FloatArray) -> tuple[FloatArray, ...]:
        """V clipped, node by node, into the velocity and acceleration limits, a joint about to
        leave its position range braking as hard as the band lets it; and the positions rolled
        out from q₀ (so the iterate meets every hard constraint)."""
        s, lim, h = self.settings, self.limits, self.settings.node_spacing_s
        vmax = s.velocity_share * lim.dq_max
        dv = s.accel_share * lim.ddq_max * h
        lo = np.minimum(lim.q_min + s.position_margin, q0)
        hi = np.maximum(lim.q_max - s.position_margin, q0)
        Vp = np.empty_like(V)
        Q = np.empty_like(V)
        prev_v, prev_q = v0, q0
        for j in range(V.shape[0]):
            v = np.clip(np.clip(V[j], prev_v - dv, prev_v + dv), -vmax, vmax)
            q = prev_q + 0.5 * h * (prev_v + v)
            out = (q > hi) | (q < lo)
            if out.any():
                v = np.where(out, np.clip(np.zeros(self.n), prev_v - dv, prev_v + dv), v)
                q = prev_q + 0.5 * h * (prev_v + v)
            Vp[j], Q[j] = v, q
            prev_v, prev_q = v, q
        return Vp, Q

    # -- evaluation ------------------------------------------------------------------
    def _evaluate(
        self, Q: FloatArray, V: FloatArray, x_ref: FloatArray, poses: list[FloatArray]
    ) -> _Eval:
        s, h = self.settings, self.settings.node_spacing_s
        N = Q.shape[0]
        ev = _Eval(np.empty((N, 3)), np.empty((N, 3, self.n)), np.empty((N, self.n, self.n)))
        kinetic = 0.0
        penalty_d = 0.0
        self.collision.reset()
        for j in range(N):
            kin = self.model.kinematics(Q[j])
            ev.x_err[j] = kin.x - x_ref[j]
            ev.J[j] = kin.J
            ev.M[j] = kin.M
            kinetic += 0.5 * h * float(V[j] @ kin.M @ V[j])
            rows = self.collision.rows(self.model, kin, poses[j])
            d = rows.distances[: rows.G.shape[0]]
            ev.clearance = min(ev.clearance, rows.min_clearance)
            if d.size:
                penalty_d += max(0.0, float(s.collision_margin_m - d.min()))
            keep = (d < s.row_distance_m) & np.any(rows.G != 0.0, axis=1)
            ev.rows_G.append(rows.G[keep])
            ev.rows_d.append(d[keep])
        ev.kinetic = kinetic
        ev.merit = (
            kinetic
            + s.task_weight * float((ev.x_err * ev.x_err).sum())
            + s.collision_penalty * penalty_d
        )
        return ev

    # -- one QP ----------------------------------------------------------------------
    def _qp(
        self,
        q0: FloatArray,
        v0: FloatArray,
        Q: FloatArray,
        ev: _Eval,
        S: FloatArray,
        radius: float,
    ) -> HorizonQP:
        """Variables: v_1..v_N (nN), then one collision slack per node (N)."""
        s, lim, h, n = self.settings, self.limits, self.settings.node_spacing_s, self.n
        N = Q.shape[0]
        nv = n * N
        nz = nv + N
        base = q0 + 0.5 * h * v0
        dq_base = (base - Q).reshape(-1)  # base − q̄_j, stacked
        H = np.zeros((nz, nz))
        g = np.zeros(nz)
        for j in range(N):
            H[j * n : (j + 1) * n, j * n : (j + 1) * n] = h * ev.M[j]
        # task: w ‖J_j (q_j − q̄_j) + e_j‖², q_j − q̄_j = (S v)_j + base − q̄_j
        JS = np.empty((3 * N, nv))
        r0 = np.empty(3 * N)
        for j in range(N):
            JS[3 * j : 3 * j + 3] = ev.J[j] @ S[j * n : (j + 1) * n]
            r0[3 * j : 3 * j + 3] = ev.x_err[j] + ev.J[j] @ dq_base[j * n : (j + 1) * n]
        H[:nv, :nv] += 2.0 * s.task_weight * (JS.T @ JS)
        g[:nv] += 2.0 * s.task_weight * (JS.T @ r0)
        H[nv:, nv:] += s.collision_slack_weight * np.eye(N)
        g[nv:] = s.collision_penalty
        H += s.regularisation * np.eye(nz)
        # positions ∩ trust region (both contain the iterate), as rows on S v
        qbar = Q.reshape(-1)
        qlo = np.minimum(np.tile(lim.q_min + s.position_margin, N), qbar)
        qhi = np.maximum(np.tile(lim.q_max - s.position_margin, N), qbar)
        base_all = np.tile(base, N)
        pos_l = np.maximum(qlo, qbar - radius) - base_all
        pos_u = np.minimum(qhi, qbar + radius) - base_all
        # acceleration: v_j − v_{j−1} ∈ ±s_a q̈_max h
        D = np.kron(np.eye(N) - np.eye(N, k=-1), np.eye(n))
        dv = np.tile(s.accel_share * lim.ddq_max * h, N)
        acc_l, acc_u = -dv, dv.copy()
        acc_l[:n] += v0
        acc_u[:n] += v0
        blocks = [np.hstack([S, np.zeros((nv, N))]), np.hstack([D, np.zeros((nv, N))])]
        lows, ups = [pos_l, acc_l], [pos_u, acc_u]
        # collision: G (q_j − q̄_j) − σ_j ≤ d̄ − d_margin
        for j, (G, d) in enumerate(zip(ev.rows_G, ev.rows_d, strict=True)):
            if not G.shape[0]:
                continue
            row = np.zeros((G.shape[0], nz))
            row[:, :nv] = G @ S[j * n : (j + 1) * n]
            row[:, nv + j] = -1.0
            blocks.append(row)
            lows.append(np.full(G.shape[0], -INFINITY))
            ups.append(d - s.collision_margin_m - G @ dq_base[j * n : (j + 1) * n])
        vmax = np.tile(s.velocity_share * lim.dq_max, N)
        lb = np.concatenate([-vmax, np.zeros(N)])
        ub = np.concatenate([vmax, np.full(N, INFINITY)])
        return HorizonQP(H, g, np.vstack(blocks), np.concatenate(lows), np.concatenate(ups), lb, ub)

    def _model_merit(self, Q: FloatArray, Qn: FloatArray, Vn: FloatArray, ev: _Eval) -> float:
        """The QP's model of φ at (Qn, Vn): M frozen, x and d linearised at Q."""
        s, h = self.settings, self.settings.node_spacing_s
        kinetic = 0.5 * h * float(np.einsum("jn,jnm,jm->", Vn, ev.M, Vn))
        dq = Qn - Q
        r = ev.x_err + np.einsum("jkn,jn->jk", ev.J, dq)
        col = 0.0
        for j, (G, d) in enumerate(zip(ev.rows_G, ev.rows_d, strict=True)):
            if G.shape[0]:
                col += max(0.0, float((s.collision_margin_m - d + G @ dq[j]).max()))
        return kinetic + s.task_weight * float((r * r).sum()) + s.collision_penalty * col

    # -- the SQP ---------------------------------------------------------------------
    def plan(
        self,
        t0: float,
        q0: FloatArray,
        v0: FloatArray,
        base_pose: FloatArray,
        warm: PathPlan | None = None,
        max_iterations: int | None = None,
        base_rate: FloatArray | None = None,
        prediction_s: float = 0.0,
    ) -> PathPlan:
        """A plan from the state (t0, q0, v0) to the path's end; `warm` (a previous plan)
        seeds the velocities, else the arm holds still. The platform is assumed to keep
        `base_rate` (default: at rest) for `prediction_s` after t0, then to stay. Raises nothing
        for a hard problem: the result says how far it got (`converged`, task error,
        clearance)."""
        start = time.perf_counter()
        s = self.settings
        q0 = np.asarray(q0, dtype=float).copy()
        # a start faster than the plan's velocity limit starts from that limit (the cycle
        # layer's own bounds bring the arm there)
        vmax = s.velocity_share * self.limits.dq_max
        v0 = np.clip(np.asarray(v0, dtype=float), -vmax, vmax)
        pose = np.asarray(base_pose, dtype=float).copy()
        rate = ZERO_RATE if base_rate is None else np.asarray(base_rate, dtype=float).copy()
        h = s.node_spacing_s
        N = self._grid(t0)
        poses = [predicted_pose(pose, rate, min((j + 1) * h, prediction_s)) for j in range(N)]
        if warm is not None:
            V = np.array([warm.sample(t0 + (j + 1) * h)[0] for j in range(N)])
        else:
            V = np.zeros((N, self.n))
        V, Q = self._project(q0, v0, V)
        x_ref = self._references(t0, poses)
        ev = self._evaluate(Q, V, x_ref, poses)
        radius = s.trust_radius
        converged = False
        iterations = 0
        limit = s.max_iterations if max_iterations is None else max_iterations
        nv = self.n * N
        S = self._integration(N)
        base = q0 + 0.5 * h * v0
        for _ in range(limit):
            iterations += 1
            qp = self._qp(q0, v0, Q, ev, S, radius)
            try:
                z = solve_horizon_qp(qp, s.qp_solver, s.qp_tolerance)
            except HorizonSolveError:
                radius *= 0.25
                if radius < s.trust_radius_min:
                    break
                continue
            Vn = z[:nv].reshape(N, self.n)
            Qn = (base + (S @ z[:nv]).reshape(N, self.n)) if N else Q
            predicted = ev.merit - self._model_merit(Q, Qn, Vn, ev)
            if predicted <= s.tolerance * (1.0 + abs(ev.merit)):
                converged = True
                break
            step_inf = float(np.abs(Qn - Q).max())
            accepted = None
            alpha = 1.0
            for _ in range(s.line_search_steps):
                Va, Qa = V + alpha * (Vn - V), Q + alpha * (Qn - Q)
                ea = self._evaluate(Qa, Va, x_ref, poses)
                if ea.merit <= ev.merit - s.armijo * alpha * predicted:
                    accepted = (Va, Qa, ea)
                    break
                alpha *= 0.5
            if accepted is None:
                radius *= 0.25
                if radius < s.trust_radius_min:
                    break
                continue
            ratio = (ev.merit - accepted[2].merit) / (alpha * predicted)
            V, Q, ev = accepted
            if alpha == 1.0 and ratio > 0.75 and step_inf >= 0.9 * radius:
                radius = min(2.0 * radius, s.trust_radius_max)
            elif alpha < 1.0 or ratio < 0.25:
                radius = max(0.5 * radius, s.trust_radius_min)
        errors = np.concatenate([[0.0], np.linalg.norm(ev.x_err, axis=1)])
        return PathPlan(
            t0=float(t0),
            h=h,
            q=np.vstack([q0, Q]),
            v=np.vstack([v0, V]),
            base_pose=pose,
            kinetic_energy_integral=ev.kinetic,
            task_error_max_m=float(errors.max()),
            task_error_m=errors,
            clearance_min_m=ev.clearance,
            iterations=iterations,
            solve_time_s=time.perf_counter() - start,
            converged=converged,
            base_rate=rate,
            prediction_s=float(prediction_s),
        )
