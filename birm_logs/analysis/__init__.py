"""Analysis of logged runs: the metrics behind compare and report."""
