"""`ke-plan`'s cycle layer as one compiled call (planner/planners/ke_plan_kernel.py): which
planners can take it, its fixed arguments, and the closed-loop step that builds the record.

A `PlanTrackingPlanner` qualifies as `ke-qp` does (`CompiledKeQp.of`: `DaqpSolver`, the collision
dampers of a prism bridge as its one constraint, a serial chain). The plan source is asked as on
the general path (`PlanTrackingPlanner.step`); the plan's nodes go into the call as arrays. A cycle
the call does not finish goes through the general path, with the planner's memory untouched:
a state (or plan) that is not finite, a pair the compiled distance cannot answer (damper_cycle's
status), QP data that are not finite, and the last fallback (`infeasible`: even the relaxed QP
without the acceleration limit has no accepted point). So the records are what the general path
gives (to rounding: the end-effector position and Jacobian, hence the plan weights W, come from
the chain's frames, not pinocchio's). tests/planner/test_ke_plan_compiled.py holds the two
together.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from planner.planners.base import CycleInput
from planner.planners.cycle_record import CycleRecord
from planner.planners.ke_plan_kernel import ke_plan_slot
from planner.planners.ke_qp_compiled import CHUNK_CYCLES, CompiledKeQp, _usual
from planner.planners.ke_qp_kernel import NOT_DONE
from planner.planners.plan_tracking_kernel import SELF_MOTION_INERTIA_MAX as _CAP

FloatArray = NDArray[np.float64]


class CompiledKePlan(CompiledKeQp):
    """The compiled cycle's fixed inputs for one `ke-plan` planner (a `PlanTrackingPlanner`)."""

    def __init__(self, planner: Any, ca: Any, settings: Any) -> None:
        super().__init__(planner, ca, settings)
        tracking = planner.tracking
        self.tracking_args = (
            float(planner.dt),
            float(tracking.plan_position_gain),
            float(tracking.plan_weight),
            float(tracking.plan_inertia_floor),
        )
        self.feedforward = bool(tracking.platform_feedforward)
        self.accept_residual = float(planner.accept_residual)
        self._u_views: list[FloatArray] = []
        self._u_out = np.zeros((0, self.n))
        self._plan_of: Any = None
        """The plan whose node arrays `_nodes` holds (they are checked once per plan)."""
        self._nodes: tuple[FloatArray, FloatArray, float, float] = (
            np.zeros((1, self.n)),
            np.zeros((1, self.n)),
            0.0,
            1.0,
        )
        self._no_pose = np.zeros(7)
        self.codes = [0] * 5
        """Cycles by the call's code (ke_qp_kernel: NOT_DONE, the general path's, first)."""

    def _new_chunk(self) -> None:
        super()._new_chunk()
        self._u_out = np.empty((CHUNK_CYCLES, self.n))
        self._u_views = list(self._u_out)

    def _plan_nodes(self, plan: Any) -> tuple[FloatArray, FloatArray, float, float]:
        """The plan's (q, v, t0, h) as the compiled call takes them, converted once per plan."""
        if plan is not self._plan_of:
            qn, vn = plan.q, plan.v
            if not (_usual(qn, qn.shape) and qn.ndim == 2 and qn.shape[1] == self.n):
                qn = np.array(qn, dtype=float, order="C")
            if not (_usual(vn, vn.shape) and vn.ndim == 2 and vn.shape[1] == self.n):
                vn = np.array(vn, dtype=float, order="C")
            self._nodes = (qn, vn, float(plan.t0), float(plan.h))
            self._plan_of = plan
        return self._nodes

    @classmethod
    def of(cls, planner: Any) -> CompiledKePlan | None:
        if not hasattr(planner, "tracking"):
            return None  # not a PlanTrackingPlanner (ke-qp has a compiled cycle of its own)
        found = super().of(planner)
        return found if isinstance(found, CompiledKePlan) else None

    def step(self, inp: CycleInput, plan: Any = None) -> CycleRecord | None:
        """The planner's record of this cycle with its plan velocity and without its other plan
        fields (the planner adds them), `plan` the plan to follow (None: the paper's QP alone);
        or None, nothing changed, when the compiled call does not finish the cycle."""
        planner, ca = self.planner, self.ca
        entry, q, dq, x_ref, xdot_ref, pose = self._inputs(inp)
        t = float(inp.t)
        dt, gain, phi, floor = self.tracking_args
        if plan is None:
            qn, vn, t0, h = self._nodes
            plan_args = (False, qn, vn, t0, h, t, dt, gain, phi, floor, _CAP)
        else:
            qn, vn, t0, h = self._plan_nodes(plan)
            plan_args = (True, qn, vn, t0, h, t, dt, gain, phi, floor, _CAP)
        own_prev = planner._prev_pose
        if self.feedforward and own_prev is not None and t - own_prev[0] > 0.0:
            ff_args = (True, own_prev[1], t - own_prev[0])
        else:
            ff_args = (False, self._no_pose, 0.0)
        model = planner.model
        M = pin.crba(model.model, model.data, q)
        prev = ca._prev_pose
        anchor = planner._last_command if planner.accel_band == "command" else None
        k = self._slot
        if k == CHUNK_CYCLES:
            self._new_chunk()
            k = 0
        code, r, row_set, min_clr, n_active, iterations, residual, ke, solve_ns = entry(
            q,
            dq,
            dq if anchor is None else anchor,
            x_ref,
            xdot_ref,
            pose,
            pose if prev is None else prev,
            prev is not None,
            M,
            self.model_args,
            self.cycle_args,
            self.collision_args,
            self.settings_address,
            self.check_tol,
            self.relax_weight,
            self.accept_residual,
            plan_args,
            ff_args,
            self._out,
            self._u_out,
            k,
        )
        self.codes[code] += 1
        if code == NOT_DONE:
            return None
        self._slot = k + 1
        views = self._views
        dq_cmd = views[0][k]
        ca.queries += ca._n_pair_rows
        pose_copy = pose.copy()
        ca._prev_pose = pose_copy
        ca._last = None  # no `rows` call made this cycle
        planner._last_command = dq_cmd
        planner._prev_pose = (t, pose_copy)
        planner._u = self._u_views[k] if plan is not None else None
        record = self.record(
            views,
            k,
            (code, r, row_set, min_clr, n_active, iterations, residual, ke, solve_ns),
            t,
            int(inp.index),
            q,
            dq,
            x_ref,
            xdot_ref,
            pose,
        )
        record.plan_velocity = self._u_views[k]
        return record

    def _dispatch(self, *args: Any) -> Any:
        """`ke_plan_slot` through numba's dispatcher; the overload it chose for the usual
        vectors is kept and called directly from then on (`CompiledKeQp._dispatch`): the plan
        arrays are always C-contiguous float64 (`_plan_nodes`), the rest the caller's checks."""
        out = ke_plan_slot(*args)
        dispatcher: Any = ke_plan_slot
        overloads = getattr(dispatcher, "overloads", None)  # none under NUMBA_DISABLE_JIT=1
        if overloads is not None and all(_usual(a, a.shape) for a in args[:7]):
            cres = overloads.get(tuple(dispatcher.typeof_pyval(a) for a in args))
            if cres is not None:
                self._entry = cres.entry_point
        return out
