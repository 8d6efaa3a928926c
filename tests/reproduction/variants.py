"""The assumptions a Sec. V verdict may hang on, one changed at a time.

Each variant is built from the shipped files without editing them: the scenario TOML text of a
built-in scenario with keys set (and a `# VARIANT` comment saying what changed, so the log's
`scenario.toml` attachment tells), and for the end-effector placement a URDF generated in memory
from `planner/robot/urdf/birm.urdf` (the log carries it as `robot.urdf`).
"""

from __future__ import annotations

import math
import re
import tomllib
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from planner.robot.model import RobotModel, default_urdf_text
from planner.world.scenario import Scenario, builtin_scenario_text, parse_scenario

FloatArray = NDArray[np.float64]

DEG = math.pi / 180.0
EE_JOINT = "ee_joint"
PLATFORM_SHAPE = "platform"
"""The collision sphere of the detection platform; it moves with the end effector."""
Q5 = 4
"""Index of joint 5 (the platform's wrist)."""


class VariantError(Exception):
    """A variant cannot be built from the shipped files (they changed shape)."""


@dataclass(frozen=True)
class Variant:
    key: str
    label: str
    """Column heading in the table."""
    changes: str
    """What differs from the project's assumptions, in words (also written into the TOML)."""
    base: str = "bridge-i"
    ee_along_boom_m: float | None = None
    """End effector this far out along the boom axis from joint 5 (instead of 0.3 m above it)."""
    q5_limit_rad: float | None = None
    """Joint 5's range ±this (instead of the URDF's ±π)."""
    ddq_max: float | None = None
    """One acceleration limit for every joint (rad/s², m/s² for the prismatic joint 3)."""

    @property
    def is_project(self) -> bool:
        return self.ee_along_boom_m is None and self.q5_limit_rad is None and self.ddq_max is None


PROJECT = Variant("project", "project, Bridge-I", "none: the shipped bridge-i scenario and URDF")
BRIDGE_II = Variant(
    "bridge-ii", "project, Bridge-II", "none: the shipped bridge-ii scenario", base="bridge-ii"
)
FLIP_CANDIDATES: tuple[Variant, ...] = (
    Variant(
        "ee-along-boom",
        "EE 0.3 m along the boom",
        "end effector 0.3 m out along the boom axis from joint 5 (the platform sphere with it), "
        "q0 re-solved so FK(q0) = P1",
        ee_along_boom_m=0.3,
    ),
    Variant("q5-90", "joint 5 ±90°", "joint 5 range ±90° instead of ±180°", q5_limit_rad=90 * DEG),
    Variant(
        "q5-360", "joint 5 ±360°", "joint 5 range ±360° instead of ±180°", q5_limit_rad=360 * DEG
    ),
    Variant(
        "acc-2.5deg",
        "2.5 deg/s²",
        "acceleration limit 2.5 deg/s² (the printed 0.25 off by a factor 10) on every joint",
        ddq_max=2.5 * DEG,
    ),
    Variant(
        "acc-0.25rad",
        "0.25 rad/s²",
        "acceleration limit 0.25 rad/s² (the printed number read in rad/s²) on every joint",
        ddq_max=0.25,
    ),
)
ALL_VARIANTS: tuple[Variant, ...] = (PROJECT, BRIDGE_II, *FLIP_CANDIDATES)


# ------------------------------------------------------------------------------ TOML text
def _toml_value(value: float | Sequence[float]) -> str:
    if isinstance(value, int | float):
        return repr(float(value))
    return "[" + ", ".join(repr(float(v)) for v in value) + "]"


def set_toml_key(text: str, table: str, key: str, value: float | Sequence[float]) -> str:
    """`text` with `table.key = value`: the key's line replaced, or inserted under the header.

    Line-based so the file's comments survive; the result is parsed back and must hold exactly
    `value` (a multi-line value or a moved table raises VariantError rather than a wrong run)."""
    lines = text.splitlines()
    header = re.compile(rf"^\s*\[{re.escape(table)}\]\s*(#.*)?$")
    start = next((i for i, line in enumerate(lines) if header.match(line)), None)
    if start is None:
        raise VariantError(f"no [{table}] table in the scenario")
    end = next(
        (i for i in range(start + 1, len(lines)) if lines[i].lstrip().startswith("[")), len(lines)
    )
    assignment = re.compile(rf"^\s*{re.escape(key)}\s*=")
    new_line = f"{key} = {_toml_value(value)}"
    at = next((i for i in range(start + 1, end) if assignment.match(lines[i])), None)
    if at is None:
        lines.insert(start + 1, new_line)
    else:
        lines[at] = new_line
    out = "\n".join(lines) + "\n"
    got = tomllib.loads(out)[table][key]
    want = [float(value)] if isinstance(value, int | float) else [float(v) for v in value]
    if np.atleast_1d(np.asarray(got, dtype=float)).tolist() != want:
        raise VariantError(f"setting {table}.{key} did not round-trip (multi-line value?)")
    return out


# ------------------------------------------------------------------------------ URDF text
def _parse_with_comments(urdf_text: str) -> ET.Element:
    parser = ET.XMLParser(target=ET.TreeBuilder(insert_comments=True))
    return ET.fromstring(urdf_text, parser=parser)


def _joint(root: ET.Element, name: str) -> ET.Element:
    for j in root.iter("joint"):
        if j.get("name") == name:
            return j
    raise VariantError(f"URDF has no joint '{name}'")


def _xyz(el: ET.Element | None, what: str) -> FloatArray:
    origin = None if el is None else el.find("origin")
    if origin is None:
        raise VariantError(f"{what} has no <origin>")
    return np.array([float(v) for v in origin.get("xyz", "0 0 0").split()], dtype=float)


def _set_xyz(el: ET.Element, xyz: FloatArray) -> None:
    origin = el.find("origin")
    assert origin is not None  # _xyz checked it
    origin.set("xyz", " ".join(f"{v:.9g}" for v in xyz))


def ee_along_boom_urdf(offset_m: float, urdf_text: str | None = None) -> str:
    """The URDF with the end effector (and the platform sphere) `offset_m` out along the boom.

    The boom's axis is the offset from joint 4 to joint 5 (joint 5's origin in the boom's
    frame; the frames are parallel at q = 0, as the URDF states), so the new end effector lies
    on the line through both joints, beyond joint 5."""
    text = default_urdf_text() if urdf_text is None else urdf_text
    root = _parse_with_comments(text)
    ee = _joint(root, EE_JOINT)
    parent = ee.find("parent")
    wrist_link = None if parent is None else parent.get("link")
    wrist = next((j for j in root.iter("joint") if _child(j) == wrist_link), None)
    if wrist is None:
        raise VariantError(f"no joint moves the end effector's link '{wrist_link}'")
    boom = _xyz(wrist, f"joint '{wrist.get('name')}'")
    xyz = offset_m * boom / np.linalg.norm(boom)
    _set_xyz(ee, xyz)
    shapes = [
        c
        for link in root.iter("link")
        if link.get("name") == wrist_link
        for c in link.iter("collision")
        if c.get("name") == PLATFORM_SHAPE
    ]
    if len(shapes) != 1:
        raise VariantError(f"link '{wrist_link}' has no single '{PLATFORM_SHAPE}' collision")
    _xyz(shapes[0], PLATFORM_SHAPE)
    _set_xyz(shapes[0], xyz)
    root.insert(
        0,
        ET.Comment(
            f" VARIANT (tests/reproduction): end effector and platform sphere {offset_m:g} m"
            f" along the boom axis from joint 5, xyz = {' '.join(f'{v:.6g}' for v in xyz)}"
            " in its link frame, instead of 0.3 m above the joint-5 axis. "
        ),
    )
    # The declaration and the header comment (the URDF's list of assumptions) precede the root.
    prolog = text[: text.index("<robot")] if "<robot" in text else ""
    return prolog + ET.tostring(root, encoding="unicode")


def _child(joint: ET.Element) -> str | None:
    c = joint.find("child")
    return None if c is None else c.get("link")


# ------------------------------------------------------------------------------ IK
def solve_position_ik(
    model: RobotModel,
    target: FloatArray,
    seed: FloatArray,
    free: Sequence[int],
    *,
    tol_m: float = 1e-12,
    max_iter: int = 100,
) -> FloatArray:
    """q with FK(q) = target, moving only the joints `free` from `seed` (Newton steps on the
    least-squares solution of the free columns of J; the others keep their seed values)."""
    q = np.array(seed, dtype=float)
    cols = list(free)
    for _ in range(max_iter):
        err = np.asarray(target, dtype=float) - model.fk(q)
        if float(np.linalg.norm(err)) <= tol_m:
            return q
        J = model.jacobian(q)[:, cols]
        q[cols] += np.linalg.lstsq(J, err, rcond=None)[0]
    raise VariantError(f"IK did not reach {target.tolist()} within {max_iter} steps")


# ------------------------------------------------------------------------------ scenario
def build_scenario(v: Variant) -> Scenario:
    """The scenario of a variant, parsed exactly as `birm simulate` parses a TOML file."""
    text = builtin_scenario_text(v.base)
    text = f"# VARIANT (tests/reproduction) {v.key}: {v.changes}\n" + text
    base = parse_scenario(text)
    urdf: str | None = None
    if v.ee_along_boom_m is not None:
        urdf = ee_along_boom_urdf(v.ee_along_boom_m)
        model = RobotModel(urdf, base.ee_frame)
        # Keep joints 1 and 5 where the project starts them; the mast, its slide and the boom
        # (joints 2-4) bring the moved end effector back onto P1.
        q0 = solve_position_ik(model, base.path.waypoints[0], base.q0, free=(1, 2, 3))
        text = set_toml_key(text, "robot", "q0", q0.tolist())
    if v.q5_limit_rad is not None:
        q_min, q_max = base.limits.q_min.copy(), base.limits.q_max.copy()
        q_min[Q5], q_max[Q5] = -v.q5_limit_rad, v.q5_limit_rad
        text = set_toml_key(text, "limits", "q_min", q_min.tolist())
        text = set_toml_key(text, "limits", "q_max", q_max.tolist())
    if v.ddq_max is not None:
        text = set_toml_key(text, "limits", "ddq_max", [v.ddq_max] * base.limits.q_min.size)
    return parse_scenario(text, urdf_text=urdf)
