"""`birm simulate --live`: a plain websockets client speaking the Foxglove protocol subscribes to
/tf and /joint_states and receives them; the log written meanwhile is the run without --live."""

from __future__ import annotations

import asyncio
import json
import os
import re
import struct
import subprocess
import sys
from pathlib import Path
from typing import Any

from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.JointStates_pb2 import JointStates
from websockets.asyncio.client import connect

from birm_logs.runs.log_diff import cycle_differences
from birm_logs.runs.recorded_runs import record_simulation
from planner.world.scenario import load_scenario
from tests.foxglove.conftest import decode_without_birm

CYCLES = 150
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
"""foxglove-sdk 0.30 serves the Foxglove WebSocket protocol as `foxglove.sdk.v1` (and refuses a
client offering only the older name `foxglove.websocket.v1`); the messages are the same."""
_MESSAGE_DATA = 0x01


def _birm() -> list[str]:
    return [str(Path(sys.executable).with_name("birm"))]


async def _client(url: str, topics: set[str]) -> dict[str, list[bytes]]:
    """Subscribe to ``topics`` once advertised; collect message payloads until the server
    closes (the run ended)."""
    got: dict[str, list[bytes]] = {t: [] for t in topics}
    by_sub: dict[int, str] = {}
    async with connect(url, subprotocols=SUBPROTOCOLS, max_size=None) as ws:  # type: ignore[arg-type]
        assert ws.subprotocol in SUBPROTOCOLS
        try:
            async for frame in ws:
                if isinstance(frame, str):
                    msg = json.loads(frame)
                    if msg.get("op") == "advertise":
                        subs = []
                        for ch in msg["channels"]:
                            if ch["topic"] in topics:
                                sid = len(by_sub) + 1
                                by_sub[sid] = ch["topic"]
                                subs.append({"id": sid, "channelId": ch["id"]})
                                assert ch["encoding"] == "protobuf"
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                elif frame[0] == _MESSAGE_DATA:
                    sid, _log_time = struct.unpack_from("<IQ", frame, 1)
                    got[by_sub[sid]].append(bytes(frame[13:]))
        except Exception:  # the server stopping ends the connection either way
            pass
    return got


def test_live_view_serves_the_run_and_leaves_the_log_alone(tmp_path: Path) -> None:
    live_log = tmp_path / "live.mcap"
    args = ["simulate", "bridge-i", "-o", str(live_log), "--cycles", str(CYCLES)]
    args += ["--live", "--port", "0", "--live-wait", "60"]
    env = dict(os.environ, COLUMNS="200")
    proc = subprocess.Popen(
        _birm() + args, stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env
    )
    try:
        assert proc.stderr is not None
        url = None
        for line in proc.stderr:
            m = re.search(r"live view on (ws://\S+)", line)
            if m:
                url = m.group(1)
                break
        assert url is not None and url.startswith("ws://127.0.0.1:")
        got = asyncio.run(asyncio.wait_for(_client(url, {"/tf", "/joint_states"}), 120))
        _out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    assert got["/tf"] and got["/joint_states"]
    tf = FrameTransforms.FromString(got["/tf"][-1])
    assert [t.child_frame_id for t in tf.transforms][:3] == ["platform", "link1", "link2"]
    js = JointStates.FromString(got["/joint_states"][-1])
    assert [j.name for j in js.joints] == [f"joint{i}" for i in range(1, 6)]

    # the same run recorded without --live: the same cycles and the same Foxglove channels
    plain = tmp_path / "plain.mcap"
    record_simulation(load_scenario("bridge-i"), "ke-alm", plain, cycles=CYCLES)
    assert cycle_differences(live_log, plain) == []
    a, b = decode_without_birm(live_log), decode_without_birm(plain)
    assert a.keys() == b.keys()
    for topic in a:
        assert len(a[topic]["messages"]) == len(b[topic]["messages"]), topic
    for topic in ("/tf", "/joint_states", "/robot_description"):
        assert _untimed(a[topic]) == _untimed(b[topic])
    # the last state the client saw is the last cycle of the log
    last = b["/joint_states"]["messages"][-1]["msg"]["joints"]
    assert [j.position for j in js.joints] == [j["position"] for j in last]


def _untimed(channel: dict[str, Any]) -> list[Any]:
    """The messages without their time stamps (wall clock of the run's start)."""

    def strip(x: Any) -> Any:
        if isinstance(x, dict):
            return {k: strip(v) for k, v in x.items() if k != "timestamp"}
        if isinstance(x, list):
            return [strip(v) for v in x]
        return x

    return [strip(m["msg"]) for m in channel["messages"]]
