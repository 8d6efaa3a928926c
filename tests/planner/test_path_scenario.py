"""The time law, the built-in scenarios and the scenario file's error messages."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from planner.errors import ScenarioError
from planner.world.path import WaypointPath, quintic
from planner.world.scenario import (
    builtin_scenario_names,
    builtin_scenario_text,
    load_scenario,
    parse_scenario,
)

P = np.array(
    [[0, -0.3815, -2.843], [0, -0.3815, -2.2353], [0, 1.5185, -2.043], [0, 1.5185, -1.343]]
)


def test_quintic_law_rests_at_both_ends() -> None:
    assert quintic(0.0) == (0.0, 0.0, 0.0)
    assert quintic(1.0) == (1.0, 0.0, 0.0)
    s, ds, _ = quintic(0.5)
    assert s == pytest.approx(0.5) and ds == pytest.approx(1.875)


def test_path_passes_every_waypoint_at_rest_and_velocity_is_the_derivative() -> None:
    path = WaypointPath(P, np.array([30.0, 60.0, 30.0]), 2.0, 2.0)
    for t, w in zip([0.0, 32.0, 92.0, 122.0, 124.0], [0, 1, 2, 3, 3], strict=True):
        x, v = path.sample(t)
        assert np.allclose(x, P[w]) and np.allclose(v, 0.0)
    h = 1e-5
    for t in np.linspace(0.5, 123.5, 50):
        fd = (path.sample(t + h)[0] - path.sample(t - h)[0]) / (2 * h)
        assert np.allclose(path.sample(t)[1], fd, atol=1e-8)
    assert path.duration == pytest.approx(124.0)


@pytest.mark.parametrize("name", ["bridge-i", "bridge-ii"])
def test_builtin_scenarios_load_and_start_at_their_first_waypoint(name: str) -> None:
    assert name in builtin_scenario_names()
    sc = load_scenario(name)
    assert np.allclose(sc.model().fk(sc.q0), sc.path.waypoints[0], atol=1e-9)
    assert sc.cycles > 0 and sc.dt > 0
    assert np.all(sc.q0 >= sc.limits.q_min) and np.all(sc.q0 <= sc.limits.q_max)


def test_bridge_i_uses_the_papers_waypoints_and_literal_acceleration_limit() -> None:
    sc = load_scenario("bridge-i")
    assert np.allclose(sc.path.waypoints, P)
    assert np.allclose(sc.limits.ddq_max, np.deg2rad(0.25))


def _edit(old: str, new: str) -> str:
    text = builtin_scenario_text("bridge-i")
    assert old in text
    return text.replace(old, new, 1)


@pytest.mark.parametrize(
    ("old", "new", "key"),
    [
        ("dt = 0.02", "dt = -0.02", "dt"),
        ("durations = [30.0, 60.0, 30.0]", "durations = [30.0, 60.0]", "path.durations"),
        ("durations = [30.0, 60.0, 30.0]", "durations = [30.0, 0.0, 30.0]", "path.durations"),
        ("kp = 2.0", 'kp = "fast"', "controller.kp"),
        ("d_s = ", "d_s = -1.0 #", "safety.d_s"),
        ("ddq_max = [", "ddq_max = [-1.0, ", "limits.ddq_max"),
        ('urdf = "builtin:birm"', 'urdf = "missing.urdf"', "robot.urdf"),
    ],
)
def test_bad_values_name_their_key(old: str, new: str, key: str) -> None:
    with pytest.raises(ScenarioError) as err:
        parse_scenario(_edit(old, new))
    assert err.value.key.startswith(key)


def test_not_toml_and_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="not valid TOML"):
        parse_scenario("this is = = not toml")
    with pytest.raises(ScenarioError, match="neither a built-in"):
        load_scenario(tmp_path / "nope.toml")


def test_scenario_file_round_trip(tmp_path: Path) -> None:
    f = tmp_path / "mine.toml"
    f.write_text(builtin_scenario_text("bridge-i"))
    sc = load_scenario(f)
    assert sc.source_text == builtin_scenario_text("bridge-i")
