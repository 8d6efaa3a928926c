"""Cost of the Foxglove channels (issue 17), in one run:

    python tests/benchmarks/bench_foxglove.py [--cycles 5000] [--repeat 5] [--live-cycles 300]

1. The recorder per cycle with and without Foxglove's channels (``Recorder(...,
   foxglove=False)``), on real Bridge-I cycles of ke-alm (recorded once, written again and again;
   the two variants alternate, median of ``--repeat``). Goal: with / without <= 2.
2. The live view: its cost per cycle as the loop pays it (``simulate`` hands ke-alm's compiled
   blocks through ``TeeSink`` to ``LiveView.write_block``), ``LiveView.write`` record by record
   (what a sink without blocks pays), and a closed-loop simulation's cycle (planner + recorder +
   live view), without a client and with a websockets client subscribed to every channel.
   Goal: the live view's cost in the loop with a client <= 1 % of the loop's cycle (the whole loop
   with and without a client is printed too; on a shared 2-core machine it varies by ±30 %
   between runs, far more than the live view costs).

Times are CPU time of the loop's thread (``time.thread_time``): the machine is shared, and wall
time would measure the other processes too.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from birm_logs.io.recorder import Recorder
from birm_logs.runs.recorded_runs import TeeSink
from birm_logs.viz.live_view import LiveView
from planner.planners.cycle_block import CycleBlock
from planner.planners.cycle_record import ListSink
from planner.planners.registry import make_planner
from planner.sim.run_info import run_info_for
from planner.sim.simulator import simulate
from planner.world.scenario import load_scenario


def _cycles(n: int) -> tuple[Any, list[Any]]:
    sc = load_scenario("bridge-i")
    planner = make_planner("ke-alm", sc)
    sink = ListSink()
    simulate(sc, planner, sink, cycles=min(n, 400))
    base = sink.records
    records = []
    for k in range(n):  # the same states again, at later times
        r = base[k % len(base)]
        records.append(type(r)(**{**r.__dict__, "t": k * sc.dt, "index": k}))
    return run_info_for(sc, planner), records


class _BlockList:
    """Keeps the compiled blocks `simulate` hands to a sink that takes them."""

    def __init__(self) -> None:
        self.blocks: list[CycleBlock] = []

    def write(self, record: Any) -> None:
        raise AssertionError("the ke-alm closed loop hands blocks, not records")

    def write_block(self, block: CycleBlock) -> None:
        self.blocks.append(block)


def _blocks(n: int) -> list[CycleBlock]:
    """n cycles of ke-alm's closed loop on Bridge-I, as the compiled blocks the loop hands on."""
    sc = load_scenario("bridge-i")
    sink = _BlockList()
    simulate(sc, make_planner("ke-alm", sc), sink, cycles=n)
    return sink.blocks


def recorder_cost(records: list[Any], info: Any, foxglove: bool, tmp: Path) -> float:
    """µs per cycle of ``Recorder.write``: CPU time of the calling thread (the controller's
    loop; the recorder compresses and writes on its own thread), so that the other processes on
    a shared machine do not enter the figure."""
    path = tmp / f"fox-{foxglove}.mcap"
    with Recorder(path, info, foxglove=foxglove) as rec:
        rec.write(records[0])  # the first cycle compiles/loads the encoders
        t0 = time.thread_time()
        for r in records[1:]:
            rec.write(r)
        dt = time.thread_time() - t0
    return dt / (len(records) - 1) * 1e6


class _Client:
    """A websockets client subscribed to every channel of a LiveView, reading in a thread."""

    def __init__(self, url: str) -> None:
        from websockets.sync.client import connect

        self.ws = connect(url, subprotocols=["foxglove.sdk.v1"], max_size=None)  # type: ignore[list-item]
        self.messages = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                frame = self.ws.recv(timeout=0.5)
                if isinstance(frame, str):
                    msg = json.loads(frame)
                    if msg.get("op") == "advertise":
                        subs = [{"id": c["id"], "channelId": c["id"]} for c in msg["channels"]]
                        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                else:
                    self.messages += 1
        except Exception:
            return

    def close(self) -> None:
        self._stop.set()
        self.ws.close()
        self._thread.join(2)


def live_costs(
    info: Any, records: list[Any], cycles: int, repeat: int, tmp: Path
) -> dict[str, Any]:
    """LiveView.write alone over ``records``, and the closed-loop simulation's cycle (planner,
    recorder, live view) over ``cycles``; without and with a client, alternating, medians."""
    sc = load_scenario("bridge-i")
    blocks = _blocks(len(records))
    block_cycles = sum(b.count for b in blocks)
    runs: dict[bool, list[tuple[float, float, float, int | None]]] = {False: [], True: []}
    for _ in range(repeat):
        for client in (False, True):
            live = LiveView(info, port=0)
            c = _Client(live.url) if client else None
            if c is not None:
                live.wait_for_client(10)
            t0 = time.thread_time()
            for r in records:
                live.write(r)
            write_us = (time.thread_time() - t0) / len(records) * 1e6
            t0 = time.thread_time()
            for b in blocks:
                live.write_block(b)
            block_us = (time.thread_time() - t0) / block_cycles * 1e6
            planner = make_planner("ke-alm", sc)
            with Recorder(tmp / f"live-{client}.mcap", info) as rec:
                t0 = time.thread_time()
                simulate(sc, planner, TeeSink(rec, live), cycles=cycles)
                loop_us = (time.thread_time() - t0) / cycles * 1e6
            live.close()
            runs[client].append((block_us, write_us, loop_us, None if c is None else c.messages))
            if c is not None:
                c.close()
    return {
        ("client" if client else "no client"): {
            "block_us": statistics.median(x[0] for x in rs),
            "write_us": statistics.median(x[1] for x in rs),
            "loop_us": statistics.median(x[2] for x in rs),
            "received": rs[-1][3],
            "n": len(rs),
        }
        for client, rs in runs.items()
    }


def run(cycles: int, repeat: int, live_cycles: int) -> dict[str, Any]:
    info, records = _cycles(cycles)
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        costs: dict[bool, list[float]] = {False: [], True: []}
        for _ in range(repeat):
            for fox in (False, True):
                costs[fox].append(recorder_cost(records, info, fox, tmp))
        live = live_costs(info, records, live_cycles, max(1, repeat // 2), tmp)
    without, with_ = statistics.median(costs[False]), statistics.median(costs[True])
    ratio = with_ / without
    loop_ratio = live["client"]["loop_us"] / live["no client"]["loop_us"]
    share = live["client"]["block_us"] / live["no client"]["loop_us"]
    record_share = live["client"]["write_us"] / live["no client"]["loop_us"]
    return {
        "bench": "foxglove",
        "config": {"cycles": cycles, "repeat": repeat, "live_cycles": live_cycles},
        "rows": [
            {
                "name": "recorder without Foxglove channels",
                "median_us": without,
                "all": costs[False],
            },
            {"name": "recorder with Foxglove channels", "median_us": with_, "all": costs[True]},
            *({"name": f"live view, {k}", **v} for k, v in live.items()),
        ],
        "ratios": [
            {
                "name": "recorder with / without Foxglove channels",
                "value": ratio,
                "baseline": f"Recorder(foxglove=False) ({without:.1f} µs/cycle)",
                "goal": "<= 2",
                "met": ratio <= 2.0,
            },
            {
                "name": "live view in the loop (blocks) with a client / simulate loop cycle",
                "value": share,
                "baseline": f"closed-loop cycle ({live['no client']['loop_us']:.0f} µs)",
                "goal": "<= 0.01",
                "met": share <= 0.01,
            },
            {
                "name": "LiveView.write record by record with a client / simulate loop cycle",
                "value": record_share,
                "baseline": f"closed-loop cycle ({live['no client']['loop_us']:.0f} µs)",
                "goal": None,
                "met": None,
            },
            {
                "name": "simulate loop with a live client / without",
                "value": loop_ratio,
                "baseline": f"loop without a client ({live['no client']['loop_us']:.0f} µs/cycle)",
                "goal": None,
                "met": None,
            },
        ],
        "targets": [],
    }


def print_report(res: dict[str, Any]) -> None:
    for r in res["rows"]:
        if "median_us" in r:
            print(f"{r['name']:<40}: {r['median_us']:8.2f} µs/cycle (median of {len(r['all'])})")
        else:
            print(
                f"{r['name']:<40}: in the loop (blocks) {r['block_us']:6.2f} µs/cycle, "
                f"LiveView.write {r['write_us']:6.2f} µs/cycle, "
                f"simulate loop {r['loop_us']:8.1f} µs/cycle (medians of {r['n']}), "
                f"messages received {r['received']}"
            )
    for q in res["ratios"]:
        print(f"{q['name']:<40}: {q['value']:.4g} (goal {q['goal']}, met: {q['met']})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, default=5000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--live-cycles", type=int, default=300)
    ap.add_argument("--quick", action="store_true", help="1000 cycles, 2 repeats, 100 live")
    ap.add_argument("--json", type=Path, help="write the results as JSON here")
    a = ap.parse_args()
    if a.quick:
        a.cycles, a.repeat, a.live_cycles = 1000, 2, 100
    res = run(a.cycles, a.repeat, a.live_cycles)
    print_report(res)
    if a.json:
        a.json.write_text(json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
