"""birm's version: the installed distribution's metadata (pyproject.toml's `version`), the one
source of `birm --version`, of `software_version` in every log and of the MCAP `library`
string. A module of its own so that anything may import it without loading the planner."""

from importlib import metadata


def _installed_version() -> str:
    try:
        return metadata.version("birm")
    except metadata.PackageNotFoundError:  # a source tree on sys.path, not installed
        return "0+unknown"


__version__: str = _installed_version()
