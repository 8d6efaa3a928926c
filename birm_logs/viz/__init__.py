"""Views of logs: the report figures and Rerun streaming."""
