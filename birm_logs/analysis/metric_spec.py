"""The one specification of the metrics of a logged run (`birm compare`).

Each `Metric` names a key of `compare --json`, its unit (SI), its kind (int, float or str: the
JSON type when defined; undefined values are null), what it means, and whether it depends on the
machine rather than on the run. The order of `METRICS` is the key order of `compare --json` (the
keys DESIGN.md promises first). Generated from it: `METRIC_KEYS` (the promised head),
the report's Markdown table (`REPORT_TABLE`: key, header, scale), the runs dataset's typed
columns (`DATASET_COLUMNS`) and the sample fixtures' machine-dependent keys. Adding a metric:
one `Metric` here (plus, if wanted, its key in REPORT_TABLE_KEYS or DATASET_KEYS), its value in
`MetricsAccumulator.result`, and its test. Definitions of the computations: docs/analysis.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

Kind = Literal["int", "float", "str"]


@dataclass(frozen=True)
class Metric:
    key: str
    unit: str
    """SI unit ("" for counts, names and ratios)."""
    kind: Kind
    description: str
    promised: bool = False
    """One of the keys DESIGN.md lists for `compare --json` (they come first, in this order)."""
    machine_dependent: bool = False
    """Depends on the machine or the path, not on the run (left out of fixture comparisons)."""
    header: str | None = None
    """The report table's column header."""
    scale: float = 1.0
    """The report table shows value × scale (e.g. m → mm)."""


def joint_key(kind: str, j: int) -> str:
    """The per-joint violation key of joint j (0-based, as the ``q_j`` columns)."""
    return f"{kind}_violations_{j}"


def joint_metrics(n: int) -> tuple[Metric, ...]:
    """The per-joint violation counts of a robot of n joints; they follow METRICS in
    `compare --json`."""
    return tuple(
        Metric(
            joint_key(kind, j),
            "",
            "int",
            f"cycles where joint {j} (column q_{j}) leaves its {kind} limit",
        )
        for kind in ("position", "velocity", "acceleration")
        for j in range(n)
    )


METRICS: tuple[Metric, ...] = (
    Metric("log", "", "str", "the log's path", True, True),
    Metric("planner", "", "str", "planner name from the log", True, header="planner"),
    Metric("cycles", "", "int", "cycles in the log", True, header="cycles"),
    Metric(
        "kinetic_energy_mean", "J", "float", "mean of K_k = ½ q̇ᵀM(q)q̇", True, header="KE mean (J)"
    ),
    Metric("kinetic_energy_max", "J", "float", "max of K_k", True, header="KE max (J)"),
    Metric(
        "kinetic_energy_integral",
        "J s",
        "float",
        "Σ K_k h_k, h_k = t_{k+1} − t_k (Δt at the end and across a gap)",
        True,
        header="∫KE dt (J·s)",
    ),
    Metric(
        "mechanical_energy",
        "J",
        "float",
        "Σ_k Σ_i |τ_ik q̇_ik| h_k, τ from inverse dynamics",
        True,
        header="mech. energy (J)",
    ),
    Metric(
        "tracking_error_rms",
        "m",
        "float",
        "RMS of ‖x_ref(t_k) − FK(q_k)‖",
        True,
        header="track RMS (mm)",
        scale=1e3,
    ),
    Metric(
        "tracking_error_max",
        "m",
        "float",
        "max of ‖x_ref(t_k) − FK(q_k)‖",
        True,
        header="track max (mm)",
        scale=1e3,
    ),
    Metric(
        "min_clearance",
        "m",
        "float",
        "minimum signed robot–bridge distance, recomputed",
        True,
        header="min clear. (m)",
    ),
    Metric("collision_cycles", "", "int", "cycles with clearance < 0", True, header="collisions"),
    Metric(
        "position_violations",
        "",
        "int",
        "cycles with a joint outside [q_min, q_max]",
        True,
        header="q viol.",
    ),
    Metric("velocity_violations", "", "int", "cycles with |q̇| > q̇_max", True, header="q̇ viol."),
    Metric("acceleration_violations", "", "int", "cycles with |q̈| > q̈_max", True, header="q̈ viol."),
    Metric(
        "infeasible_cycles", "", "int", "cycles with status infeasible", True, header="infeasible"
    ),
    Metric("relaxed_cycles", "", "int", "cycles with status relaxed", True, header="relaxed"),
    Metric(
        "solve_time_p50",
        "s",
        "float",
        "median solve time",
        True,
        True,
        header="solve p50 (ms)",
        scale=1e3,
    ),
    Metric(
        "solve_time_p99",
        "s",
        "float",
        "99th percentile of the solve time",
        True,
        True,
        header="solve p99 (ms)",
        scale=1e3,
    ),
    Metric("iterations_mean", "", "float", "mean solver iterations", True, header="iter. mean"),
    Metric("iterations_max", "", "int", "max solver iterations", True, header="iter. max"),
    Metric("solver", "", "str", "solver name from the log"),
    Metric("scenario", "", "str", "scenario name from the log"),
    Metric("duration", "s", "float", "t_last − t_first + Δt"),
    Metric("dt", "s", "float", "the control period Δt"),
    Metric("min_clearance_logged", "m", "float", "the planner's own minimum clearance claim"),
    Metric("velocity_limit_ratio_max", "", "float", "max |q̇| / q̇_max"),
    Metric("acceleration_limit_ratio_max", "", "float", "max |q̈| / q̈_max"),
    Metric("ok_cycles", "", "int", "cycles with status ok"),
    Metric("error_cycles", "", "int", "cycles with status error"),
    Metric("solve_time_max", "s", "float", "max solve time", machine_dependent=True),
    Metric("nan_cycles", "", "int", "cycles with a non-finite q, q̇, x_ref or pose"),
    Metric("gaps", "", "int", "index jumps ≠ 1 or time steps outside (1 ± 0.5)·Δt"),
    Metric("missing_cycles", "", "int", "cycles the index skips"),
    Metric(
        "tracking_error_reason",
        "",
        "str",
        "why the tracking error is null (no reference, no consecutive cycles); null if defined",
    ),
)
"""The metrics of every log; `joint_metrics(n)` follow them."""

PLAN_METRICS: tuple[Metric, ...] = (
    *(
        Metric(f"plan_{state}_cycles", "", "int", f"cycles whose plan status is {state}")
        for state in ("ok", "none", "stale", "failed")
    ),
    Metric("replans", "", "int", "re-plan attempts that finished (`replan` events)"),
    Metric("replans_accepted", "", "int", "re-plans that became the plan"),
    Metric("replans_rejected", "", "int", "re-plans rejected (or failed); the old plan stayed"),
    Metric("replan_solve_time_p50", "s", "float", "median re-plan time", machine_dependent=True),
    Metric("replan_solve_time_max", "s", "float", "max re-plan time", machine_dependent=True),
)
"""Keys a log with plan fields (`ke-plan`) adds after METRICS, in this order
(birm_logs/analysis/plan_metrics.py); a log without them has none of these keys."""

PLAN_MACHINE_DEPENDENT_KEYS: tuple[str, ...] = tuple(
    m.key for m in PLAN_METRICS if m.machine_dependent
)

BY_KEY: dict[str, Metric] = {m.key: m for m in METRICS}

METRIC_KEYS: tuple[str, ...] = tuple(m.key for m in METRICS if m.promised)
"""The keys DESIGN.md promises for `birm compare --json`, in their order."""

MACHINE_DEPENDENT_KEYS: tuple[str, ...] = tuple(m.key for m in METRICS if m.machine_dependent)

REPORT_TABLE_KEYS: tuple[str, ...] = (
    "planner",
    "cycles",
    "kinetic_energy_mean",
    "kinetic_energy_max",
    "kinetic_energy_integral",
    "mechanical_energy",
    "tracking_error_rms",
    "tracking_error_max",
    "min_clearance",
    "collision_cycles",
    "position_violations",
    "velocity_violations",
    "acceleration_violations",
    "relaxed_cycles",
    "infeasible_cycles",
    "solve_time_p50",
    "solve_time_p99",
    "iterations_mean",
    "iterations_max",
)
"""The report's Markdown table, in column order (each metric has a `header`)."""

REPORT_TABLE: tuple[tuple[str, str, float], ...] = tuple(
    (k, BY_KEY[k].header or k, BY_KEY[k].scale) for k in REPORT_TABLE_KEYS
)
"""(key, header, scale) of each report table column."""

DATASET_KEYS: tuple[str, ...] = (
    "cycles",
    "collision_cycles",
    "position_violations",
    "velocity_violations",
    "acceleration_violations",
    "infeasible_cycles",
    "relaxed_cycles",
    "ok_cycles",
    "iterations_max",
    "duration",
    "kinetic_energy_mean",
    "kinetic_energy_max",
    "kinetic_energy_integral",
    "mechanical_energy",
    "tracking_error_rms",
    "tracking_error_max",
    "min_clearance",
    "solve_time_p50",
    "solve_time_p99",
    "iterations_mean",
)
"""The metrics the runs dataset keeps as typed columns, in the order of its (fixed) schema."""


def dataset_keys(kind: Kind) -> tuple[str, ...]:
    """DATASET_KEYS of one kind, in order."""
    return tuple(k for k in DATASET_KEYS if BY_KEY[k].kind == kind)


def ordered(row: dict[str, object]) -> dict[str, object]:
    """`row` with the specified keys first, in METRICS order, then any others as they came."""
    head = {m.key: row[m.key] for m in METRICS if m.key in row}
    return head | {k: v for k, v in row.items() if k not in head}
