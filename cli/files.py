"""The files a command is given and writes: which log a name means, and outputs that would
replace an input (refused before any work)."""

from __future__ import annotations

import sys
import tomllib
from collections.abc import Iterable
from pathlib import Path

from birm_logs.mcap.constants import MAGIC
from cli.errors import CliError


def require_log(path: Path) -> Path:
    """The log exists and starts like MCAP; otherwise one clear error."""
    from birm_logs.errors import NotMcapError

    if not path.exists():
        raise CliError(f"no such log: {path}")
    if not path.is_file():
        raise CliError(f"not a file: {path}")
    with path.open("rb") as f:
        head = f.read(len(MAGIC))
    if head != MAGIC:
        raise NotMcapError(f"{path} is not an MCAP file (it does not start with the MCAP magic)")
    return path


def find_log(path: Path) -> Path:
    """`require_log`, except that a name whose recording never finished (the writer was killed,
    or kept its data after a failure) means the newest unfinished recording of that name: it
    is named on stderr and read instead. When the name exists and a newer unfinished
    recording sits beside it, the name is read and the other one pointed out."""
    from birm_logs.io.outputs import find_partials

    partials = find_partials(path)
    if partials and path.exists():
        try:
            newer = partials[0].stat().st_mtime_ns > path.stat().st_mtime_ns
        except OSError:
            newer = False
        if newer:
            print(
                f"birm: note: an unfinished recording of {path}, newer than it, is at "
                f"{partials[0]} (name it to read it)",
                file=sys.stderr,
            )
    if not path.exists() and partials:
        others = f" ({len(partials) - 1} older one(s) beside it)" if len(partials) > 1 else ""
        print(
            f"birm: note: {path} was never finished; reading its unfinished recording "
            f"{partials[0]}{others}",
            file=sys.stderr,
        )
        return require_log(partials[0])
    return require_log(path)


def recording_status(log: Path) -> str:
    from birm_logs.io.status import recording_status as status

    return status(log)


def refuse_overwrite(inputs: Iterable[Path | str], outputs: Iterable[Path | str]) -> None:
    """One clear error when an output would replace an input (path, symlink or hard link)."""
    from birm_logs.io.outputs import refuse_inputs_as_outputs

    refuse_inputs_as_outputs(list(inputs), list(outputs))


def scenario_inputs(scenario: str) -> list[Path]:
    """The files a scenario argument reads: the TOML file and the URDF it names (a built-in
    scenario reads none)."""
    path = Path(scenario)
    if not path.is_file():
        return []
    found = [path]
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return found  # load_scenario reports it
    robot = data.get("robot")
    urdf = robot.get("urdf") if isinstance(robot, dict) else None
    if isinstance(urdf, str):
        found.append(path.parent / urdf)
    return found
