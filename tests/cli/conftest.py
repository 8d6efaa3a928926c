from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from cli.app import app


@pytest.fixture(scope="session")
def runner() -> CliRunner:
    return CliRunner()


@pytest.fixture(scope="session")
def short_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 300-cycle ke-qp log on bridge-i, made once through the CLI."""
    out = tmp_path_factory.mktemp("logs") / "short.mcap"
    result = CliRunner().invoke(
        app, ["simulate", "bridge-i", "-p", "ke-qp", "-o", str(out), "--cycles", "300"]
    )
    assert result.exit_code == 0, result.output
    return out
