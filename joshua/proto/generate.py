"""Regenerate joshua/proto/*_pb2.py from proto/*.proto with grpcio-tools' bundled protoc.

The generated code is committed so that a plain install needs no compiler; a test runs this into a
temporary folder and compares, so the committed code can never drift from the .proto file.
"""

from __future__ import annotations

import argparse
import sys
from importlib import resources
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[2]
PROTO_DIR = REPO_ROOT / "proto"
OUTPUT_DIR = REPO_ROOT / "joshua" / "proto"


def generate(out_dir: Path = OUTPUT_DIR, proto_dir: Path = PROTO_DIR) -> list[Path]:
    """Compile every .proto in `proto_dir` into `out_dir`; returns the files written."""
    from grpc_tools import protoc

    out_dir.mkdir(parents=True, exist_ok=True)
    well_known = resources.files("grpc_tools") / "_proto"
    protos = sorted(proto_dir.glob("*.proto"))
    args = [
        "protoc",
        f"-I{proto_dir}",
        f"-I{well_known}",
        f"--python_out={out_dir}",
        f"--pyi_out={out_dir}",
        *(str(p) for p in protos),
    ]
    if protoc.main(args) != 0:
        raise RuntimeError(f"protoc failed on {', '.join(p.name for p in protos)}")
    return sorted(out_dir.glob("*_pb2.py*"))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=OUTPUT_DIR)
    args = parser.parse_args(argv)
    for path in generate(args.out):
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
