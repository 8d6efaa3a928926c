"""`birm simulate --live`: the options and the start of the Foxglove live view."""

from __future__ import annotations

from typing import TYPE_CHECKING, Annotated

import typer

if TYPE_CHECKING:
    from birm_logs.viz.live_view import LiveView
    from planner.world.scenario import Scenario

Live = Annotated[
    bool,
    typer.Option(
        "--live",
        help="Also serve the run over the Foxglove WebSocket protocol (Foxglove: Open "
        "connection, Foxglove WebSocket, ws://HOST:PORT), at a display rate of 30 Hz.",
    ),
]
Host = Annotated[
    str,
    typer.Option(
        help="Address the live view listens on (127.0.0.1: this machine only; 0.0.0.0 exposes "
        "it to the network, without authentication)."
    ),
]
Port = Annotated[
    int, typer.Option(help="Port of the live view (0: any free port, printed).", min=0, max=65535)
]
LiveWait = Annotated[
    float,
    typer.Option(
        "--live-wait",
        help="Seconds to wait for a Foxglove client to subscribe before the run starts.",
        min=0.0,
    ),
]


def start_live_view(
    scenario: Scenario, planner: str, host: str, port: int, wait_s: float
) -> LiveView:
    """The live view of a run of ``planner`` on ``scenario``; says where on stderr."""
    from birm_logs.viz.live_view import LiveView
    from cli.errors import CliError

    try:
        live = LiveView.for_scenario(scenario, planner, host=host, port=port)
    except (RuntimeError, OSError) as exc:  # foxglove-sdk: address in use, bad host
        raise CliError(f"cannot start the live view on {host}:{port}: {exc}") from None
    typer.echo(
        f"live view on {live.url} (Foxglove: Open connection > Foxglove WebSocket)", err=True
    )
    if wait_s > 0 and not live.wait_for_client(wait_s):
        typer.echo(f"no client after {wait_s:g} s; running anyway", err=True)
    return live
