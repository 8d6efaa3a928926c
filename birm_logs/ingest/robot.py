"""The robot a field log is about, from a scenario (``--scenario``: the BIRM or any robot with its
bridge, limits and path, so the log can be replayed) or from a URDF alone (``--urdf``: any robot,
limits from the URDF, no obstacles, nothing to replay); and the matching of the recorded joint
names to the URDF's joints."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from birm_logs.errors import ImportInputError
from planner.errors import PlannerError
from planner.robot.model import MAX_URDF_BYTES, RobotModel, check_urdf_text
from planner.sim.run_info import scenario_fields
from planner.world.scenario import load_scenario, read_regular_text

_JOINT_BOUND = 1.0e3
"""The largest |q_min|, |q_max| (rad or m) and dq_max, ddq_max a log's limits may hold
(planner/world/scenario_schema.py LIMITS): an unbounded URDF limit is stored as this."""


@dataclass(frozen=True)
class FieldRobot:
    """Everything of a field log's run description that does not come from the recording."""

    run_fields: dict[str, Any]
    """RunInfo fields: ``urdf``, ``ee_frame``, ``limits``, and with a scenario its bridge
    (``obstacles``), ``d_s``, ``delta``, ``scenario``, ``scenario_toml``."""
    joint_names: list[str]
    """The URDF's movable joints, in model order (the order of every joint vector in the log)."""
    notes: dict[str, object] = field(default_factory=dict)
    """Where the limits came from and what was assumed (logged in the run's settings)."""


def robot_from_scenario(scenario: str) -> FieldRobot:
    """The robot, limits and bridge of a built-in scenario or a scenario TOML file."""
    try:
        sc = load_scenario(scenario)
        model = sc.model()
    except PlannerError as exc:
        raise ImportInputError(f"scenario {scenario}: {exc}") from None
    fields = scenario_fields(sc)
    del fields["dt"]  # a field log's period is its stamps'
    return FieldRobot(fields, model.joint_names, {"limits": f"scenario {sc.name}"})


def _default_ee_frame(model: pin.Model) -> str:
    bodies = [f.name for f in model.frames if f.type == pin.FrameType.BODY]
    return str(bodies[-1])  # a URDF's last link: the tip of a serial chain


def robot_from_urdf(urdf_path: Path, ee_frame: str | None = None) -> FieldRobot:
    """Any robot from its URDF: position and velocity limits as the URDF states them (an absent
    or unbounded one is stored as the largest a log holds, and said so in ``notes``); a URDF
    has no acceleration limits, so none are checked (the same bound); no obstacles."""
    try:
        text = read_regular_text(urdf_path, MAX_URDF_BYTES, "--urdf", "for a URDF")
        check_urdf_text(text)  # before pinocchio sees it (no DTD, bounded size)
        frame = ee_frame or _default_ee_frame(pin.buildModelFromXML(text))
        model = RobotModel(text, frame)
    except PlannerError as exc:
        raise ImportInputError(f"URDF {urdf_path}: {exc}") from None
    except (RuntimeError, ValueError) as exc:  # pinocchio's own parse errors
        raise ImportInputError(f"URDF {urdf_path}: cannot parse it: {exc}") from None
    q_min, q_max, dq_max = model.urdf_limits()
    unbounded = [
        name
        for name, lo, hi, v in zip(model.joint_names, q_min, q_max, dq_max, strict=True)
        if not (-_JOINT_BOUND <= lo < hi <= _JOINT_BOUND) or not 0 < v <= _JOINT_BOUND
    ]
    q_min = np.clip(np.nan_to_num(q_min, nan=-_JOINT_BOUND), -_JOINT_BOUND, _JOINT_BOUND)
    q_max = np.clip(np.nan_to_num(q_max, nan=_JOINT_BOUND), -_JOINT_BOUND, _JOINT_BOUND)
    swapped = q_min >= q_max  # a continuous joint or limits that say nothing
    q_min[swapped], q_max[swapped] = -_JOINT_BOUND, _JOINT_BOUND
    dq_max = np.where((dq_max > 0) & (dq_max <= _JOINT_BOUND), dq_max, _JOINT_BOUND)
    limits = {
        "q_min": q_min.tolist(),
        "q_max": q_max.tolist(),
        "dq_max": dq_max.tolist(),
        "ddq_max": [_JOINT_BOUND] * model.n,
    }
    return FieldRobot(
        {"urdf": text, "ee_frame": frame, "limits": limits},
        model.joint_names,
        {
            "limits": "urdf; ddq_max is not in a URDF: stored as 1000 (not checked)",
            "unbounded_joints": unbounded,
        },
    )


def parse_joint_map(text: str | None) -> dict[str, str]:
    """``a=joint1,b=joint2`` -> {recorded name: URDF joint name}."""
    if not text:
        return {}
    out: dict[str, str] = {}
    for item in text.split(","):
        src, sep, dst = (part.strip() for part in item.partition("="))
        if not sep or not src or not dst:
            raise ImportInputError(
                f"--joint-map item {item!r} is not RECORDED=URDF_JOINT (e.g. a=joint1,b=joint2)"
            )
        if src in out:
            raise ImportInputError(f"--joint-map names {src!r} twice")
        out[src] = dst
    return out


def joint_order(
    recorded: Sequence[str],
    urdf_joints: Sequence[str],
    joint_map: Mapping[str, str],
    where: str,
    path: Path,
) -> np.ndarray:
    """For each URDF joint, the position of its value among ``recorded`` names (after
    ``joint_map``). An unknown, missing or repeated joint is an error naming it."""
    mapped = [joint_map.get(name, name) for name in recorded]
    for src, dst in joint_map.items():
        if dst not in urdf_joints:
            raise ImportInputError(
                f"--joint-map maps {src!r} to {dst!r}, which is not a joint of the URDF "
                f"({', '.join(urdf_joints)})",
                path,
            )
    seen: dict[str, int] = {}
    for i, (name, orig) in enumerate(zip(mapped, recorded, strict=True)):
        if name not in urdf_joints:
            how = f" (mapped from {orig!r})" if name != orig else ""
            raise ImportInputError(
                f"{where}: unknown joint {name!r}{how}: the URDF's joints are "
                f"{', '.join(urdf_joints)} (map recorded names with --joint-map a=joint1,...)",
                path,
            )
        if name in seen:
            raise ImportInputError(f"{where}: joint {name!r} appears twice", path)
        seen[name] = i
    missing = [j for j in urdf_joints if j not in seen]
    if missing:
        raise ImportInputError(
            f"{where}: no value for joint {missing[0]!r} of the URDF"
            + (f" (nor for {', '.join(missing[1:])})" if len(missing) > 1 else ""),
            path,
        )
    return np.array([seen[j] for j in urdf_joints], dtype=np.intp)
