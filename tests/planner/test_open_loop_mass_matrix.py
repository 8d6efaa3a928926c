"""M(q) of the compiled blocks (`closed_loop_parts.chain_mass`: the chain's frames and
`chain_mass.mass_matrix_into`, which the batched open-loop loop calls on the same frames) against
pinocchio's `crba`, and the batched replay computing it without pinocchio."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from birm_logs.io.log_reader import read_cycles, read_run
from birm_logs.runs.recorded_runs import recorded_states, scenario_of_log
from planner.planners.closed_loop_parts import chain_mass
from planner.planners.open_loop import RecordedStates, _BatchPlan, open_loop_records
from planner.planners.registry import make_planner
from planner.world.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("scenario_name", ["bridge-i", "bridge-ii"])
def test_mass_matrix_equals_crba_to_rounding(scenario_name: str) -> None:
    """Random joint positions over and beyond the limits (the prismatic joint included)."""
    planner = make_planner("ke-qp", load_scenario(scenario_name))
    plan = _BatchPlan.of(planner, None)
    assert plan is not None
    model = planner.model
    rng = np.random.default_rng(3)
    q = rng.uniform(
        model.model.lowerPositionLimit - 1.0,
        model.model.upperPositionLimit + 1.0,
        size=(500, model.n),
    )
    got = np.empty((len(q), model.n, model.n))
    for k in range(len(q)):
        chain_mass(q[k], plan.fixed.model_args[0], plan.inertia_args, got[k])
    ref = np.array([pin.crba(model.model, model.data, qk) for qk in q])
    scale = np.abs(ref).max()
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-14 * scale)
    np.testing.assert_array_equal(got, np.swapaxes(got, 1, 2))


def test_the_batched_replay_does_not_call_crba(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every cycle of the log is solved in the block (none handed back to `step`, which calls
    crba), and M(q) comes from the compiled loop."""
    path = ROOT / "sample_logs" / "bridge-i.ke-qp.mcap"
    full = recorded_states(read_cycles(path))
    states = RecordedStates(*(getattr(full, f.name)[:300] for f in dataclasses.fields(full)))
    planner = make_planner("ke-qp", scenario_of_log(read_run(path)))
    calls = []
    crba = pin.crba

    def counted(*args: object) -> object:
        calls.append(1)
        return crba(*args)

    monkeypatch.setattr(pin, "crba", counted)
    batched = list(open_loop_records(planner, states, batched=True))
    assert len(batched) == len(states) and not calls
    list(open_loop_records(planner, states, batched=False))
    assert len(calls) == len(states)  # the reference path does call it (the patch is seen)
