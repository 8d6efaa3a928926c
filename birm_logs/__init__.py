"""birm_logs: MCAP recording and reading of birm runs."""

from __future__ import annotations

__version__ = "0.1.0"
