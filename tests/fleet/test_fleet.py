"""Fleet replays and compares: serial, local processes and a real Dask cluster give the same
results, also when a worker is killed (SIGKILL) in the middle of a task."""

from __future__ import annotations

import os
import signal
import threading
import time
from pathlib import Path

import pytest
from fleet_cluster import DaskCluster

from birm_logs.runs.fleet import (
    ReplayResult,
    ReplayTask,
    compare_logs,
    plan_replays,
    replay_output_name,
    run_replays,
)
from birm_logs.runs.log_diff import cycle_differences
from birm_logs.runs.recorded_runs import record_simulation
from birm_logs.runs.task_executor import FleetError
from planner.world.scenario import load_scenario

PLANNERS = ["ke-qp", "wpinv"]
KILL_CYCLES = 600  # long enough (about 1.5 s per replay) to be caught mid-task
WAIT_S = 60.0


@pytest.fixture(scope="module")
def serial(fleet_logs: list[Path], tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    out = tmp_path_factory.mktemp("serial")
    tasks = plan_replays(fleet_logs, PLANNERS, out, "closed-loop")
    tasks += plan_replays(fleet_logs[:1], ["ke-qp"], out, "open-loop")
    results = run_replays(tasks)
    assert [r.task for r in results] == tasks
    return [t.out for t in tasks]


def _same_outputs(results: list[ReplayResult], reference: list[Path]) -> None:
    assert len(results) == len(reference)
    for r, ref in zip(results, reference, strict=True):
        assert r.task.out.name == ref.name
        assert r.task.out.is_file()
        assert cycle_differences(r.task.out, ref) == [], r.task
    _no_partials(results[0].task.out.parent)


def _no_partials(directory: Path) -> None:
    assert sorted(p.name for p in directory.glob(".*partial*")) == []


def _tasks(fleet_logs: list[Path], out: Path) -> list[ReplayTask]:
    tasks = plan_replays(fleet_logs, PLANNERS, out, "closed-loop")
    return tasks + plan_replays(fleet_logs[:1], ["ke-qp"], out, "open-loop")


def test_serial_replays_are_deterministic(serial: list[Path], tmp_path: Path) -> None:
    """Two serial runs of one task decode to the same cycles (the basis of every comparison);
    only the measured solve time differs."""
    task = plan_replays([Path(serial[0])], ["ke-qp"], tmp_path)[0]
    first = run_replays([task])[0].task.out
    again = run_replays([ReplayTask(task.log, task.planner, task.mode, tmp_path / "b.mcap")])
    assert cycle_differences(first, again[0].task.out) == []
    assert cycle_differences(first, again[0].task.out, ignore=()) in ([], ["solve_time"])


def test_local_processes_match_serial(
    fleet_logs: list[Path], serial: list[Path], tmp_path: Path
) -> None:
    seen: list[tuple[int, int]] = []
    results = run_replays(
        _tasks(fleet_logs, tmp_path), workers=2, progress=lambda d, t: seen.append((d, t))
    )
    _same_outputs(results, serial)
    assert seen[0] == (0, len(serial)) and seen[-1] == (len(serial), len(serial))
    assert len({r.worker for r in results}) == 2  # both processes did work
    assert all(r.cycles > 0 for r in results)


def test_dask_cluster_matches_serial(
    dask_cluster: DaskCluster, fleet_logs: list[Path], serial: list[Path], tmp_path: Path
) -> None:
    seen: list[tuple[int, int]] = []
    results = run_replays(
        _tasks(fleet_logs, tmp_path),
        scheduler=dask_cluster.address,
        progress=lambda d, t: seen.append((d, t)),
    )
    _same_outputs(results, serial)
    assert seen[-1] == (len(serial), len(serial))
    pids = {int(r.worker.rsplit(":", 1)[1]) for r in results}
    assert pids <= set(dask_cluster.worker_pids().values())
    assert os.getpid() not in pids


def test_compare_on_dask_matches_serial(dask_cluster: DaskCluster, fleet_logs: list[Path]) -> None:
    serial_rows = compare_logs(fleet_logs)
    assert compare_logs(fleet_logs, scheduler=dask_cluster.address) == serial_rows
    assert compare_logs(fleet_logs, workers=2) == serial_rows
    assert [r["cycles"] for r in serial_rows] == [250, 250, 250]


def test_task_errors_do_not_stop_the_others(fleet_logs: list[Path], tmp_path: Path) -> None:
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not an mcap file")
    tasks = plan_replays([bad, fleet_logs[0]], ["ke-qp"], tmp_path / "out")
    with pytest.raises(FleetError) as err:
        run_replays(tasks, workers=2)
    assert [item for item, _ in err.value.failures] == [tasks[0]]
    assert "bad.mcap" in str(err.value) and "1 of 2 tasks failed" in str(err.value)
    assert err.value.results[0] is None and err.value.results[1].task == tasks[1]
    assert tasks[1].out.is_file() and not tasks[0].out.exists()
    _no_partials(tmp_path / "out")


def test_plan_rejects_two_logs_with_one_output(fleet_logs: list[Path], tmp_path: Path) -> None:
    other = tmp_path / "elsewhere"
    other.mkdir()
    twin = other / fleet_logs[0].name
    twin.write_bytes(fleet_logs[0].read_bytes())
    with pytest.raises(Exception, match="would both be replayed"):
        plan_replays([fleet_logs[0], twin], ["ke-qp"], tmp_path / "out")
    assert replay_output_name(twin, "ke-qp", "open-loop") == f"{twin.stem}.ke-qp.open-loop.mcap"


# ------------------------------------------------------------------ killed workers


@pytest.fixture(scope="module")
def long_logs(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    d = tmp_path_factory.mktemp("long-logs")
    logs = []
    for seed in (0, 1):
        out = d / f"long-s{seed}.mcap"
        record_simulation(load_scenario("bridge-i"), "ke-alm", out, cycles=KILL_CYCLES, seed=seed)
        logs.append(out)
    return logs


def _run_in_thread(**kwargs: object) -> tuple[threading.Thread, dict[str, object]]:
    box: dict[str, object] = {}

    def target() -> None:
        try:
            box["results"] = run_replays(**kwargs)  # type: ignore[arg-type]
        except BaseException as exc:
            box["error"] = exc

    thread = threading.Thread(target=target, daemon=True)
    thread.start()
    return thread, box


def _wait_for_partial(directory: Path, pids: set[int] | None = None) -> tuple[Path, int]:
    """The first temporary output (a task in the middle of its run) written by one of ``pids``,
    or by any process but this one."""
    deadline = time.monotonic() + WAIT_S
    while time.monotonic() < deadline:
        for p in directory.glob(".*.partial-*"):
            pid = int(p.name.rsplit("-", 1)[1])
            ok = pid != os.getpid() if pids is None else pid in pids
            if ok and p.stat().st_size > 0:
                return p, pid
        time.sleep(0.01)
    raise TimeoutError("no task started writing its output")


def _reference(long_logs: list[Path], directory: Path) -> list[ReplayResult]:
    return run_replays(plan_replays(long_logs, ["ke-qp"], directory))


def test_local_pool_survives_a_killed_worker(long_logs: list[Path], tmp_path: Path) -> None:
    reference = _reference(long_logs, tmp_path / "serial")
    out = tmp_path / "pool"
    out.mkdir()
    tasks = plan_replays(long_logs, ["ke-qp"], out)
    thread, box = _run_in_thread(tasks=tasks, workers=2)
    partial, pid = _wait_for_partial(out)
    os.kill(pid, signal.SIGKILL)  # a process of the pool this test started
    thread.join(WAIT_S)
    assert not thread.is_alive() and "error" not in box, box.get("error")
    results: list[ReplayResult] = box["results"]  # type: ignore[assignment]
    _same_outputs(results, [r.task.out for r in reference])
    assert not partial.exists()
    assert all(int(r.worker.rsplit(":", 1)[1]) != pid for r in results)


def test_dask_survives_a_killed_worker(
    dask_cluster: DaskCluster, long_logs: list[Path], tmp_path: Path
) -> None:
    """SIGKILL one of the two workers while it writes a replay: the scheduler reruns the task on
    the other worker; the result is complete, identical to a serial run, and the killed task's
    temporary file is gone (no half-written output under any name)."""
    reference = _reference(long_logs, tmp_path / "serial")
    out = tmp_path / "dask"
    out.mkdir()
    tasks = plan_replays(long_logs, ["ke-qp"], out)
    thread, box = _run_in_thread(tasks=tasks, scheduler=dask_cluster.address)
    by_pid = {pid: name for name, pid in dask_cluster.worker_pids().items()}
    partial, pid = _wait_for_partial(out, set(by_pid))
    final = out / partial.name.split(".partial-")[0].lstrip(".")
    dask_cluster.kill_worker(by_pid[pid])
    assert partial.exists() and not final.exists()  # killed mid-task
    thread.join(WAIT_S)
    assert not thread.is_alive() and "error" not in box, box.get("error")
    results: list[ReplayResult] = box["results"]  # type: ignore[assignment]
    _same_outputs(results, [r.task.out for r in reference])
    assert not partial.exists()
    survivor = {p for p in by_pid if p != pid}
    assert {int(r.worker.rsplit(":", 1)[1]) for r in results} <= survivor | {pid}
    redone = next(r for r in results if r.task.out == final)
    assert int(redone.worker.rsplit(":", 1)[1]) in survivor


PRETEND = (
    "import birm_logs.runs.task_executor as f; f.code_fingerprint = lambda: '0123456789abcdef'"
)
RESTORE = "import importlib, birm_logs.runs.task_executor as f; importlib.reload(f)"


def test_results_of_other_code_are_refused(
    dask_cluster: DaskCluster, fleet_logs: list[Path], tmp_path: Path
) -> None:
    """A worker with another birm (here: one that says so) gives no silently different results."""
    from distributed import Client

    with Client(dask_cluster.address, set_as_default=False) as client:
        client.run(exec, PRETEND)
        try:
            with pytest.raises(FleetError, match="workers ran other birm code"):
                compare_logs(fleet_logs[:2], scheduler=client)
        finally:
            client.run(exec, RESTORE)
        assert compare_logs(fleet_logs[:1], scheduler=client)[0]["cycles"] == 250
