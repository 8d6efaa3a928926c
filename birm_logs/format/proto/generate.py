"""Regenerate the committed protobuf modules from ``schemas/`` (needs grpcio-tools).

    python -m birm_logs.format.proto.generate          # rewrite this folder's *_pb2.py(i)
    python -m birm_logs.format.proto.generate OUT_DIR  # write them to OUT_DIR (the test does)

protoc (from grpcio-tools) stamps the generated module with a call that refuses any protobuf
runtime older than protoc itself (7.35.1 for grpcio-tools 1.86). The module uses nothing newer
than protobuf 5.27 (a serialized descriptor and the ``builder`` helpers), which is the floor
declared in pyproject.toml, so that call is removed here, deterministically, and the header says
so. ``tests/logs/test_proto.py`` checks the committed files equal a fresh run of this script.
"""

from __future__ import annotations

import re
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
SCHEMAS = ROOT / "schemas"
PROTO_FILES = ("birm/cycle.proto",)
OUT_DEFAULT = Path(__file__).resolve().parent

_CHECK = re.compile(
    r"from google\.protobuf import runtime_version as _runtime_version\n"
    r"|_runtime_version\.ValidateProtobufRuntimeVersion\(\n(?:    .*\n)*?\)\n"
)
_HEADER = "# NO CHECKED-IN PROTOBUF GENCODE\n"
_NOTE = (
    "# Checked in on purpose: regenerate with `python -m birm_logs.format.proto.generate`.\n"
    "# The protoc runtime-version check is removed by that script (see its docstring).\n"
)


def _postprocess(text: str) -> str:
    text = text.replace(_HEADER, _NOTE)
    text, _n = _CHECK.subn("", text)
    if "_runtime_version" in text:
        raise RuntimeError("protoc output changed shape: runtime version check not removed")
    return text


def generate(out_dir: Path) -> list[Path]:
    """Run protoc on every schema into ``out_dir``; return the files written."""
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [
            sys.executable,
            "-m",
            "grpc_tools.protoc",
            f"-I{SCHEMAS}",
            f"--python_out={tmp}",
            f"--pyi_out={tmp}",
            *(str(SCHEMAS / p) for p in PROTO_FILES),
        ]
        subprocess.run(cmd, check=True, capture_output=True, text=True)
        written = []
        for src in sorted(Path(tmp).rglob("*_pb2.py*")):
            dst = out_dir / src.name
            text = src.read_text(encoding="utf-8")
            if src.suffix == ".py":
                text = _postprocess(text)
            dst.write_text(text, encoding="utf-8")
            written.append(dst)
    return written


if __name__ == "__main__":
    target = Path(sys.argv[1]) if len(sys.argv) > 1 else OUT_DEFAULT
    for path in generate(target):
        print(path)
