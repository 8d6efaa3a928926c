"""What `CollisionAvoidance` measures, prepared once per robot and bridge.

`measured_shapes`: the robot's collision shapes and, with feature rows, each capsule's features
measured as shapes of their own (end spheres `<shape>@a`, `<shape>@b` and the nearest prism edge
`<shape>@edge`, docs/safety.md says why). `route_members`: which bridge members take the prism
path (prisms along world x, the paper's 2-D reduction) and which the general polytope path.
`SafetyOptions.from_raw`: the optional `[safety]` keys of a scenario that only the dampers read.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.errors import ScenarioError
from planner.geometry.polytope import ConvexPolytope, PolytopeSet
from planner.geometry.prism_distance import PrismSet
from planner.robot.model import CollisionShape
from planner.safety.damper import DEFAULT_BRAKING_SHARE
from planner.safety.kernel_inputs import KernelShapes
from planner.world.bridge import BridgeMember

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

DEFAULT_MAX_PLATFORM_SPEED = 1.0
"""m/s (and rad/s): a platform pose change faster than this is a new run, not motion."""

FEATURE_SUFFIXES = ("@a", "@b", "@edge")


@dataclass(frozen=True)
class MeasuredShapes:
    """The measured shapes: the robot's first, then the features with rows of their own."""

    names: tuple[str, ...]
    a: FloatArray
    """(S, 3) axis start in the joint frame (m)."""
    b: FloatArray
    """(S, 3) axis end (== a for a sphere)."""
    radius: FloatArray
    joint: IntArray
    parent: IntArray
    """For each measured shape, the shape it is a feature of (−1: a shape)."""
    edges_only: NDArray[np.bool_]
    """Measured against the prisms' edges along x only (the `@edge` features)."""
    features: IntArray
    """(S0, 3): for each robot shape, the rows of its end spheres a, b and nearest edge (−1)."""

    def kernel(self) -> KernelShapes:
        """The compiled path's input."""
        return KernelShapes(self.joint, self.a, self.b, self.radius, self.features)


def measured_shapes(shapes: Sequence[CollisionShape], feature_rows: bool) -> MeasuredShapes:
    """The shapes, and with `feature_rows` each capsule's three features (a sphere has none)."""
    measured = list(shapes)
    parent = [-1] * len(measured)
    edges_only = [False] * len(measured)
    features = np.full((len(shapes), 3), -1, dtype=np.int64)
    if feature_rows:
        for kind, suffix in enumerate(FEATURE_SUFFIXES):
            for i, s in enumerate(shapes):
                if np.array_equal(s.a, s.b):
                    continue  # a sphere has no features
                a, b = ((s.a, s.a), (s.b, s.b), (s.a, s.b))[kind]
                features[i, kind] = len(measured)
                measured.append(CollisionShape(s.name + suffix, s.joint_index, a, b, s.radius))
                parent.append(i)
                edges_only.append(kind == 2)
    return MeasuredShapes(
        names=tuple(s.name for s in measured),
        a=np.array([s.a for s in measured], dtype=float),
        b=np.array([s.b for s in measured], dtype=float),
        radius=np.array([s.radius for s in measured], dtype=float),
        joint=np.array([s.joint_index for s in measured], dtype=np.int64),
        parent=np.array(parent, dtype=np.int64),
        edges_only=np.array(edges_only, dtype=np.bool_),
        features=features,
    )


@dataclass(frozen=True)
class MemberRoutes:
    """The bridge members as polytopes, and which of them take the prism path."""

    polytopes: list[ConvexPolytope]
    prisms: PrismSet | None
    prism_cols: IntArray
    general: PolytopeSet | None
    general_cols: IntArray

    @property
    def prisms_in_order(self) -> bool:
        """Every member is a prism, in the members' order (the compiled path's case)."""
        return bool(np.array_equal(self.prism_cols, np.arange(len(self.polytopes))))


def route_members(
    members: Sequence[BridgeMember] | Sequence[ConvexPolytope], method: str
) -> MemberRoutes:
    """Members that are prisms along world x take the 2-D path when `method` is "auto"."""
    polys = [
        m if isinstance(m, ConvexPolytope) else ConvexPolytope(m.name, m.vertices) for m in members
    ]
    prism_cols = [
        i
        for i, m in enumerate(members)
        if method == "auto" and isinstance(m, BridgeMember) and m.section is not None
    ]
    general_cols = np.array([i for i in range(len(polys)) if i not in set(prism_cols)], dtype=int)
    prisms = None
    if prism_cols:
        prisms = PrismSet.from_members(
            [m for i in prism_cols if isinstance(m := members[i], BridgeMember)]
        )
    return MemberRoutes(
        polytopes=polys,
        prisms=prisms,
        prism_cols=np.array(prism_cols, dtype=int),
        general=PolytopeSet([polys[i] for i in general_cols]) if general_cols.size else None,
        general_cols=general_cols,
    )


@dataclass(frozen=True)
class SafetyOptions:
    """The optional `[safety]` keys the dampers read (the required ones are SafetySettings')."""

    platform_feedforward: bool = True
    record_all_pairs: bool = True
    max_platform_speed: float = DEFAULT_MAX_PLATFORM_SPEED
    braking_share: float = DEFAULT_BRAKING_SHARE
    feature_rows: bool = True

    @classmethod
    def from_raw(cls, raw: Mapping[str, Any]) -> SafetyOptions:
        """From a scenario's raw `[safety]` table; ScenarioError names a bad key."""
        d = cls()
        return cls(
            platform_feedforward=_flag(raw, "platform_feedforward", d.platform_feedforward),
            record_all_pairs=_flag(raw, "record_all_pairs", d.record_all_pairs),
            max_platform_speed=_positive(raw, "max_platform_speed", d.max_platform_speed),
            braking_share=_positive(raw, "braking_share", d.braking_share),
            feature_rows=_flag(raw, "feature_rows", d.feature_rows),
        )


def _flag(raw: Mapping[str, Any], key: str, default: bool) -> bool:
    if key not in raw:
        return default
    value = raw[key]
    if not isinstance(value, bool):
        raise ScenarioError(f"safety.{key}", f"must be true or false, got {value!r}")
    return value


def _positive(raw: Mapping[str, Any], key: str, default: float) -> float:
    if key not in raw:
        return default
    value = raw[key]
    if isinstance(value, bool) or not isinstance(value, int | float) or not value > 0:
        raise ScenarioError(f"safety.{key}", f"must be a number > 0, got {value!r}")
    return float(value)
