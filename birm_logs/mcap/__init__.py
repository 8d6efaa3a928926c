"""The MCAP container: a lean writer and a defensive low-level reader (knows only the format)."""
