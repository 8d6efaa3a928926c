"""The birm log format: names (topics, schemas, metadata), protobuf modules, cycle encode/decode."""
