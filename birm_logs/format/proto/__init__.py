"""Generated protobuf modules of schemas/ (see generate.py)."""
