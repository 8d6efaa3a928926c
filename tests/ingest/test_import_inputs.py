"""`birm import`: CSV files, optional ROS 2 topics (pose, reference), velocities differentiated
when a bag has none, and every bad input as one line `birm: error: ...`, exit 1, and nothing
left at the output."""

from __future__ import annotations

import csv
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import birm_logs
from cli.app import app
from tests.ingest.bags import JOINTS, motion, stamps_ns, write_bag, write_ros1_bag

Q_COLS = [f"q_{i}" for i in range(5)]
DQ_COLS = [f"dq_{i}" for i in range(5)]


@pytest.fixture(scope="module")
def runner() -> CliRunner:
    return CliRunner()


def _ok(runner: CliRunner, *args: str) -> str:
    result = runner.invoke(app, list(args))
    assert result.exit_code == 0, (result.stdout, result.stderr)
    return result.stdout


def _write_csv(path: Path, header: list[str], rows: np.ndarray) -> Path:
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows([[repr(float(v)) for v in r] for r in rows])
    return path


def test_csv_import_with_names_and_velocities(runner: CliRunner, tmp_path: Path) -> None:
    t = (stamps_ns() - stamps_ns()[0]) / 1e9 + 12.5  # a controller clock, not from 0
    q, dq = motion(t - 12.5)
    order = [2, 4, 0, 1, 3]  # columns out of URDF order, by name
    header = ["t", *(JOINTS[i] for i in order), *(f"dq_{JOINTS[i]}" for i in order)]
    table = _write_csv(
        tmp_path / "arm.csv", header, np.column_stack([t, q[:, order], dq[:, order]])
    )
    out = tmp_path / "arm.mcap"
    _ok(runner, "import", "csv", str(table), "-o", str(out), "--scenario", "bridge-i")
    assert "clean" in _ok(runner, "check", str(out))
    df = birm_logs.read_cycles(out)
    np.testing.assert_allclose(df[Q_COLS].to_numpy(), q, atol=1e-12)
    np.testing.assert_allclose(df[DQ_COLS].to_numpy(), dq, atol=1e-12)
    np.testing.assert_allclose(df["t"].to_numpy(), t - 12.5, atol=1e-9)
    assert birm_logs.read_run(out).settings["velocity"] == "measured"


def test_csv_import_q_columns_velocities_differentiated(runner: CliRunner, tmp_path: Path) -> None:
    t = (stamps_ns() - stamps_ns()[0]) / 1e9
    q, dq = motion(t)
    table = _write_csv(tmp_path / "q.csv", ["t", *Q_COLS], np.column_stack([t, q]))
    out = tmp_path / "q.mcap"
    _ok(runner, "import", "csv", str(table), "-o", str(out), "--scenario", "bridge-i")
    df = birm_logs.read_cycles(out)
    assert birm_logs.read_run(out).settings["velocity"] == "differentiated"
    # central differences on the jittered grid: close to the true velocity inside
    err = np.abs(df[DQ_COLS].to_numpy() - dq)[1:-1]
    assert err.max() < 2e-3, err.max()


def _pose_and_reference(writer: object, ts: object, stamps: np.ndarray) -> None:
    pose_t = ts.types["geometry_msgs/msg/PoseStamped"]  # type: ignore[attr-defined]
    point_t = ts.types["geometry_msgs/msg/PointStamped"]  # type: ignore[attr-defined]
    g = ts.types  # type: ignore[attr-defined]
    header, stamp = g["std_msgs/msg/Header"], g["builtin_interfaces/msg/Time"]
    c_pose = writer.add_connection("/platform", pose_t.__msgtype__, typestore=ts)  # type: ignore[attr-defined]
    c_ref = writer.add_connection("/ee_reference", point_t.__msgtype__, typestore=ts)  # type: ignore[attr-defined]
    for ns in range(int(stamps[0]), int(stamps[-1]) + 1, 50_000_000):  # 20 Hz
        s = (ns - int(stamps[0])) / 1e9
        h = header(stamp=stamp(sec=ns // 10**9, nanosec=ns % 10**9), frame_id="bridge")
        pose = g["geometry_msgs/msg/Pose"](
            position=g["geometry_msgs/msg/Point"](x=0.1 * s, y=0.0, z=0.0),
            orientation=g["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
        )
        writer.write(c_pose, ns, ts.serialize_cdr(pose_t(header=h, pose=pose), pose_t.__msgtype__))  # type: ignore[attr-defined]
        point = g["geometry_msgs/msg/Point"](x=0.0, y=-0.38, z=-2.8 + 0.01 * s)
        writer.write(
            c_ref, ns, ts.serialize_cdr(point_t(header=h, point=point), point_t.__msgtype__)
        )  # type: ignore[attr-defined]


def test_ros2_pose_and_reference_topics_no_velocities(runner: CliRunner, tmp_path: Path) -> None:
    bag = write_bag(tmp_path / "bag", "mcap", velocity=False, extra=_pose_and_reference)
    out = tmp_path / "f.mcap"
    _ok(
        runner, "import", "ros2", str(bag), "-o", str(out), "--scenario", "bridge-i",
        "--pose-topic", "/platform", "--reference-topic", "/ee_reference",
    )  # fmt: skip
    assert "clean" in _ok(runner, "check", str(out))
    df = birm_logs.read_cycles(out)
    t = df["t"].to_numpy()
    for name in ("x_ref", "xdot_ref", "base_pose"):
        assert f"{name}_0" in df
    np.testing.assert_allclose(df["base_pose_0"], 0.1 * t, atol=1e-12)  # pose at each stamp
    t_next = np.append(t[1:], t[-1] + birm_logs.read_run(out).dt)
    np.testing.assert_allclose(df["x_ref_2"], -2.8 + 0.01 * np.minimum(t_next, 3.0), atol=1e-12)
    np.testing.assert_allclose(df["xdot_ref_2"], 0.01, atol=1e-9)
    assert birm_logs.read_run(out).settings["velocity"] == "differentiated"


def _swap_stamps() -> np.ndarray:
    s = stamps_ns().copy()
    s[40], s[41] = s[41], s[40]
    return s


def _nan_at_7(k: int, q: np.ndarray) -> np.ndarray:
    if k == 7:
        q[2] = np.nan
    return q


BAD_BAGS: dict[str, tuple[Callable[[Path], Path], list[str], str]] = {
    "unknown joint": (
        lambda d: write_bag(d / "bag", names=["joint4", "joint1", "gripper", "joint3", "joint2"]),
        [],
        "unknown joint 'gripper'",
    ),
    "missing topic": (lambda d: write_bag(d / "bag"), ["--joint-topic", "/arm/joints"], "no topic"),
    "non-monotonic stamps": (
        lambda d: write_bag(d / "bag", "mcap", stamps=_swap_stamps()),
        [],
        "do not strictly increase at sample 41",
    ),
    "NaN in positions": (
        lambda d: write_bag(d / "bag", edit=_nan_at_7),
        [],
        "position of joint 'joint5' is nan at sample 7",  # bag position 2: joint5
    ),
    "empty bag": (lambda d: write_bag(d / "bag", messages=False), [], "no messages"),
    "ROS 1 bag": (lambda d: write_ros1_bag(d / "old.bag"), [], "a ROS 1 bag"),
    "mapped to no joint": (lambda d: write_bag(d / "bag"), ["--joint-map", "x=elbow"], "'elbow'"),
}


@pytest.mark.parametrize("case", list(BAD_BAGS))
def test_bad_bag_is_one_line_and_leaves_nothing(
    runner: CliRunner, tmp_path: Path, case: str
) -> None:
    make, extra, message = BAD_BAGS[case]
    bag = make(tmp_path)
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    out = out_dir / "field.mcap"
    result = runner.invoke(
        app, ["import", "ros2", str(bag), "-o", str(out), "--scenario", "bridge-i", *extra]
    )
    assert result.exit_code == 1, (result.stdout, result.stderr)
    lines = [ln for ln in result.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("birm: error: "), result.stderr
    assert message in lines[0]
    assert list(out_dir.iterdir()) == []  # no log, no temporary file, no lock


@pytest.mark.parametrize(
    ("header", "cell", "message"),
    [
        (["t", *JOINTS[:4], "wrist"], None, "unknown joint 'wrist'"),
        (["t", *JOINTS[:4]], None, "no value for joint 'joint5'"),
        (["time", *JOINTS], None, "no 't' column"),
        (["t", *JOINTS], (5, 3, "nan"), "position of joint 'joint3' is nan at sample 5"),
        (["t", *JOINTS], (9, 0, "0.0"), "do not strictly increase"),
    ],
)
def test_bad_csv_is_one_line_and_leaves_nothing(
    runner: CliRunner, tmp_path: Path, header: list[str], cell: tuple[int, int, str] | None,
    message: str,
) -> None:  # fmt: skip
    t = (stamps_ns()[:50] - stamps_ns()[0]) / 1e9
    q, _ = motion(t)
    rows = np.column_stack([t, q])[:, : len(header)].astype(object)
    if cell is not None:
        rows[cell[0], cell[1]] = cell[2]  # (row, CSV column, text)
    table = tmp_path / "bad.csv"
    with table.open("w", newline="") as f:
        csv.writer(f).writerows([header, *rows.tolist()])
    out = tmp_path / "out" / "x.mcap"
    result = runner.invoke(
        app, ["import", "csv", str(table), "-o", str(out), "--scenario", "bridge-i"]
    )
    assert result.exit_code == 1, (result.stdout, result.stderr)
    lines = [ln for ln in result.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("birm: error: ") and message in lines[0], lines
    assert not out.parent.exists() or list(out.parent.iterdir()) == []


def test_robot_named_exactly_once(runner: CliRunner, tmp_path: Path) -> None:
    bag = write_bag(tmp_path / "bag")
    result = runner.invoke(app, ["import", "ros2", str(bag), "-o", str(tmp_path / "x.mcap")])
    assert result.exit_code == 1
    assert "exactly one of --scenario" in result.stderr


def _pose_topics(writer: object, ts: object, stamps: np.ndarray) -> None:
    """The same platform motion as Odometry on /odom and as TFMessage on /tf (frame
    'platform', beside another frame that must be ignored)."""
    g = ts.types  # type: ignore[attr-defined]
    odom_t, tf_t = g["nav_msgs/msg/Odometry"], g["tf2_msgs/msg/TFMessage"]
    c_odom = writer.add_connection("/odom", odom_t.__msgtype__, typestore=ts)  # type: ignore[attr-defined]
    c_tf = writer.add_connection("/tf", tf_t.__msgtype__, typestore=ts)  # type: ignore[attr-defined]
    c, s2 = np.cos(0.05), np.sin(0.05)  # a fixed heading of 0.1 rad
    for ns in range(int(stamps[0]), int(stamps[-1]) + 1, 40_000_000):  # 25 Hz
        s = (ns - int(stamps[0])) / 1e9
        h = g["std_msgs/msg/Header"](
            stamp=g["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9),
            frame_id="bridge",
        )
        quat = g["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=s2, w=c)
        pose = g["geometry_msgs/msg/Pose"](
            position=g["geometry_msgs/msg/Point"](x=0.0, y=0.2 * s, z=0.0), orientation=quat
        )
        odom = odom_t(
            header=h,
            child_frame_id="platform",
            pose=g["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
            twist=g["geometry_msgs/msg/TwistWithCovariance"](
                twist=g["geometry_msgs/msg/Twist"](
                    linear=g["geometry_msgs/msg/Vector3"](x=0.0, y=0.2, z=0.0),
                    angular=g["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
                ),
                covariance=np.zeros(36),
            ),
        )
        writer.write(c_odom, ns, ts.serialize_cdr(odom, odom_t.__msgtype__))  # type: ignore[attr-defined]

        def tf(child: str, y: float, h: object = h, quat: object = quat) -> object:
            return g["geometry_msgs/msg/TransformStamped"](
                header=h,
                child_frame_id=child,
                transform=g["geometry_msgs/msg/Transform"](
                    translation=g["geometry_msgs/msg/Vector3"](x=0.0, y=y, z=0.0), rotation=quat
                ),
            )

        msg = tf_t(transforms=[tf("camera", 9.0), tf("platform", 0.2 * s)])
        writer.write(c_tf, ns, ts.serialize_cdr(msg, tf_t.__msgtype__))  # type: ignore[attr-defined]


@pytest.mark.parametrize(
    "flags", [["--pose-topic", "/odom"], ["--pose-topic", "/tf", "--pose-frame", "platform"]]
)
def test_platform_pose_from_odometry_or_tf(
    runner: CliRunner, tmp_path: Path, flags: list[str]
) -> None:
    bag = write_bag(tmp_path / "bag", extra=_pose_topics)
    out = tmp_path / "f.mcap"
    _ok(runner, "import", "ros2", str(bag), "-o", str(out), "--scenario", "bridge-i", *flags)
    df = birm_logs.read_cycles(out)
    np.testing.assert_allclose(df["base_pose_1"], 0.2 * df["t"], atol=1e-12)
    np.testing.assert_allclose(df["base_pose_5"], np.sin(0.05), atol=1e-12)
    np.testing.assert_allclose(df["base_pose_6"], np.cos(0.05), atol=1e-12)


def test_tf_pose_needs_its_frame(runner: CliRunner, tmp_path: Path) -> None:
    bag = write_bag(tmp_path / "bag", extra=_pose_topics)
    result = runner.invoke(
        app,
        [
            "import",
            "ros2",
            str(bag),
            "-o",
            str(tmp_path / "f.mcap"),
            "--scenario",
            "bridge-i",
            "--pose-topic",
            "/tf",
        ],
    )
    assert result.exit_code == 1 and "--pose-frame" in result.stderr
    result = runner.invoke(
        app,
        ["import", "ros2", str(bag), "-o", str(tmp_path / "f.mcap"), "--scenario", "bridge-i",
         "--pose-topic", "/tf", "--pose-frame", "base_link"],
    )  # fmt: skip
    assert result.exit_code == 1 and "no transform to child frame 'base_link'" in result.stderr
    assert not (tmp_path / "f.mcap").exists()


ARM3 = Path(__file__).parents[1] / "any_robot" / "arm3.urdf"


def test_any_robot_from_its_urdf(runner: CliRunner, tmp_path: Path) -> None:
    """A 3-joint arm (not the BIRM), named in the bag as the vendor calls its joints."""
    stamps = stamps_ns()
    t = (stamps - stamps[0]) / 1e9
    q = np.column_stack(
        [0.1 + 0.0 * t, 0.2 + 0.05 * np.sin(t), 0.5 * np.sin(2 * t)]
    )  # wrist, lift, turret
    dq = np.column_stack([0.0 * t, 0.05 * np.cos(t), np.cos(2 * t)])
    bag = write_bag(tmp_path / "bag", names=["j3", "j2", "j1"], joints=(q, dq))
    out = tmp_path / "arm3.mcap"
    _ok(
        runner, "import", "ros2", str(bag), "-o", str(out), "--urdf", str(ARM3),
        "--joint-map", "j1=turret,j2=lift,j3=wrist",
    )  # fmt: skip
    assert "clean" in _ok(runner, "check", str(out))
    df = birm_logs.read_cycles(out)
    assert [c for c in df.columns if c.startswith("q_")] == ["q_0", "q_1", "q_2"]
    np.testing.assert_array_equal(df["q_0"], q[:, 2])  # turret first, as in the URDF
    np.testing.assert_array_equal(df["dq_1"], dq[:, 1])
    run = birm_logs.read_run(out)
    assert run.settings["joint_names"] == ["turret", "lift", "wrist"]
    assert run.limits["q_max"] == [3.0, 0.5, 2.0] and run.obstacles == [] and run.d_s is None
    # nothing to replay it in: said in one line
    result = runner.invoke(app, ["replay", str(out), "-p", "ke-qp", "-o", str(tmp_path / "rp")])
    assert result.exit_code == 1 and "import it with --scenario" in result.stderr


def test_unset_header_stamps_fall_back_to_receive_times(runner: CliRunner, tmp_path: Path) -> None:
    stamps = stamps_ns()
    bag = write_bag(tmp_path / "bag", stamps=np.zeros_like(stamps), received=stamps)
    out = tmp_path / "f.mcap"
    _ok(runner, "import", "ros2", str(bag), "-o", str(out), "--scenario", "bridge-i")
    assert birm_logs.read_run(out).settings["stamps"].startswith("bag receive time")
    t = birm_logs.read_cycles(out)["t"].to_numpy()
    np.testing.assert_array_equal(np.round(t * 1e9).astype(np.int64), stamps - stamps[0])
