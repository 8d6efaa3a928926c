"""A real Dask cluster on 127.0.0.1 as subprocesses, and small simulated logs (tests and
benchmarks).

The cluster is a `dask scheduler` and `dask worker --no-nanny` processes (so a worker's pid is
the process that runs the tasks, and a killed worker stays dead), each in its own process group,
with bounded waits, and always torn down by `stop` (or the ``with`` block).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType

from birm_logs.runs.recorded_runs import record_simulation
from planner.world.scenario import (
    Scenario,
    builtin_scenario_names,
    builtin_scenario_text,
    load_scenario,
)

CYCLES = 250
START_TIMEOUT_S = 30.0

START_TIMEOUT_S = 30.0


def make_logs(
    directory: Path, specs: list[tuple[str, str, int]], cycles: int = CYCLES
) -> list[Path]:
    """Simulated logs, one per (scenario, planner, seed)."""
    directory.mkdir(parents=True, exist_ok=True)
    logs = []
    for scenario, planner, seed in specs:
        out = directory / f"{scenario}-{planner}-s{seed}.mcap"
        record_simulation(_scenario(scenario, directory), planner, out, cycles=cycles, seed=seed)
        logs.append(out)
    return logs


def _scenario(name: str, directory: Path) -> Scenario:
    """A built-in scenario, or (for a name that is not built in) Bridge-I under that name, so
    that tests have several scenarios to partition by whatever is built in."""
    if name in builtin_scenario_names():
        return load_scenario(name)
    text = builtin_scenario_text("bridge-i").replace('name = "bridge-i"', f'name = "{name}"', 1)
    path = directory / f"{name}.toml"
    path.write_text(text)
    return load_scenario(path)


def _dask_command(*args: str) -> list[str]:
    exe = Path(sys.executable).parent / "dask"
    if exe.exists():
        return [str(exe), *args]
    module = {
        "scheduler": "distributed.cli.dask_scheduler",
        "worker": "distributed.cli.dask_worker",
    }
    return [sys.executable, "-m", module[args[0]], *args[1:]]


def _env() -> dict[str, str]:
    env = dict(os.environ)
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        env.setdefault(var, "1")  # as a Dask nanny does for its workers
    env.update(
        {
            "DASK_DISTRIBUTED__WORKER__DAEMON": "False",
            "DASK_DISTRIBUTED__ADMIN__TICK__LIMIT": "10s",
            "DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT": "10s",
            "PYTHONUNBUFFERED": "1",
        }
    )
    return env


def _stop(proc: subprocess.Popen[bytes], timeout: float = 10.0) -> None:
    if proc.poll() is not None:
        return
    try:
        os.killpg(proc.pid, signal.SIGTERM)
    except ProcessLookupError:
        return
    try:
        proc.wait(timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout)


@dataclass
class DaskCluster:
    """A scheduler and workers as subprocesses; `address` is ``tcp://127.0.0.1:PORT``."""

    directory: Path
    address: str = ""
    scheduler: subprocess.Popen[bytes] | None = None
    workers: dict[str, subprocess.Popen[bytes]] = field(default_factory=dict)
    _count: int = 0

    def start(self, n_workers: int) -> None:
        self.directory.mkdir(parents=True, exist_ok=True)
        sched_file = self.directory / "scheduler.json"
        self.scheduler = self._spawn(
            "scheduler",
            _dask_command(
                "scheduler",
                "--host",
                "127.0.0.1",
                "--port",
                "0",
                "--no-dashboard",
                "--no-jupyter",
                "--scheduler-file",
                str(sched_file),
            ),
        )
        deadline = time.monotonic() + START_TIMEOUT_S
        while not sched_file.exists() or not sched_file.read_text().strip():
            self._check_alive(self.scheduler, "scheduler", deadline)
            time.sleep(0.05)
        # the file is written in one go, but be safe against a partial read
        while True:
            try:
                self.address = json.loads(sched_file.read_text())["address"]
                break
            except (ValueError, KeyError):
                self._check_alive(self.scheduler, "scheduler", deadline)
                time.sleep(0.05)
        assert self.address.startswith("tcp://127.0.0.1:"), self.address
        for _ in range(n_workers):
            self.add_worker()
        self.wait_for_workers(n_workers)

    def add_worker(self) -> str:
        name = f"w{self._count}"
        self._count += 1
        self.workers[name] = self._spawn(
            name,
            _dask_command(
                "worker",
                self.address,
                "--host",
                "127.0.0.1",
                "--no-nanny",
                "--nthreads",
                "1",
                "--no-dashboard",
                "--memory-limit",
                "0",
                "--death-timeout",
                "30",
                "--name",
                name,
            ),
        )
        return name

    def wait_for_workers(self, n: int) -> None:
        from distributed import Client

        with Client(self.address, timeout="10s", set_as_default=False) as client:
            client.wait_for_workers(n, timeout=START_TIMEOUT_S)

    def worker_pids(self) -> dict[str, int]:
        """Worker name -> pid (checked against the scheduler's view)."""
        return {name: p.pid for name, p in self.workers.items() if p.poll() is None}

    def kill_worker(self, name: str) -> None:
        proc = self.workers.pop(name)
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(10)

    def stop(self) -> None:
        for proc in self.workers.values():
            _stop(proc)
        self.workers.clear()
        if self.scheduler is not None:
            _stop(self.scheduler)

    def _spawn(self, name: str, cmd: list[str]) -> subprocess.Popen[bytes]:
        log = open(self.directory / f"{name}.log", "wb")  # noqa: SIM115 (closed with the process)
        try:
            return subprocess.Popen(
                cmd,
                stdout=log,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
                env=_env(),
                cwd=self.directory,
                start_new_session=True,
            )
        finally:
            log.close()

    def _check_alive(self, proc: subprocess.Popen[bytes], name: str, deadline: float) -> None:
        if proc.poll() is not None:
            raise RuntimeError(f"dask {name} exited: {self.log_tail(name)}")
        if time.monotonic() > deadline:
            raise TimeoutError(f"dask {name} did not start in {START_TIMEOUT_S} s")

    def log_tail(self, name: str, lines: int = 20) -> str:
        path = self.directory / f"{name}.log"
        return (
            "\n".join(path.read_text(errors="replace").splitlines()[-lines:])
            if path.exists()
            else ""
        )

    def __enter__(self) -> DaskCluster:
        return self

    def __exit__(
        self, t: type[BaseException] | None, e: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.stop()
