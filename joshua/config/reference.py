"""Generate the config reference (docs/config_reference.md) from proto/joshua.proto itself.

protoc writes a descriptor set with source info, so the field comments in the .proto become the
reference's descriptions; a test regenerates it and compares, so the docs cannot drift from the proto.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from importlib import resources
from pathlib import Path

from google.protobuf import descriptor_pb2

from joshua.proto.generate import PROTO_DIR, REPO_ROOT

REFERENCE_PATH = REPO_ROOT / "docs" / "config_reference.md"
_SCALARS = {
    descriptor_pb2.FieldDescriptorProto.TYPE_DOUBLE: "double",
    descriptor_pb2.FieldDescriptorProto.TYPE_FLOAT: "float",
    descriptor_pb2.FieldDescriptorProto.TYPE_INT64: "int64",
    descriptor_pb2.FieldDescriptorProto.TYPE_UINT64: "uint64",
    descriptor_pb2.FieldDescriptorProto.TYPE_INT32: "int32",
    descriptor_pb2.FieldDescriptorProto.TYPE_UINT32: "uint32",
    descriptor_pb2.FieldDescriptorProto.TYPE_BOOL: "bool",
    descriptor_pb2.FieldDescriptorProto.TYPE_STRING: "string",
    descriptor_pb2.FieldDescriptorProto.TYPE_BYTES: "bytes",
}
# SourceCodeInfo path tags (descriptor.proto field numbers)
_MESSAGE, _ENUM, _FIELD, _NESTED, _NESTED_ENUM, _VALUE = 4, 5, 2, 3, 4, 2


def _descriptor_set(proto: Path) -> descriptor_pb2.FileDescriptorProto:
    from grpc_tools import protoc

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "set.pb"
        well_known = resources.files("grpc_tools") / "_proto"
        args = ["protoc", f"-I{proto.parent}", f"-I{well_known}", "--include_source_info",
                f"--descriptor_set_out={out}", str(proto)]
        if protoc.main(args) != 0:
            raise RuntimeError(f"protoc failed on {proto}")
        files = descriptor_pb2.FileDescriptorSet.FromString(out.read_bytes())
    return files.file[-1]


def _comments(file: descriptor_pb2.FileDescriptorProto) -> dict[tuple[int, ...], str]:
    found = {}
    for location in file.source_code_info.location:
        text = (location.leading_comments or location.trailing_comments).strip()
        if text:
            found[tuple(location.path)] = " ".join(line.strip() for line in text.splitlines())
    return found


def _type_name(field: descriptor_pb2.FieldDescriptorProto, maps: dict[str, str]) -> str:
    if field.type_name:
        short = field.type_name.rsplit(".", 1)[-1]
        if field.type_name in maps:
            return maps[field.type_name]
        name = field.type_name.removeprefix(".joshua.")
        return f"[{short}](#{name.lower().replace('.', '')})" if not name.startswith(".google") else short
    return _SCALARS[field.type]


def _render_enum(enum, path, comments, full_name, lines):
    lines += [f"### {full_name}", ""]
    if path in comments:
        lines += [comments[path], ""]
    lines += ["| value | number | description |", "| --- | --- | --- |"]
    for i, value in enumerate(enum.value):
        lines.append(f"| `{value.name}` | {value.number} | {comments.get((*path, _VALUE, i), '')} |")
    lines.append("")


def _render_message(message, path, comments, full_name, lines):
    maps = {}
    for nested in message.nested_type:
        if nested.options.map_entry:
            key, value = nested.field
            maps[f".joshua.{full_name}.{nested.name}"] = f"map<{_type_name(key, {})}, {_type_name(value, {})}>"
    lines += [f"### {full_name}", ""]
    if path in comments:
        lines += [comments[path], ""]
    lines += ["| field | type | description |", "| --- | --- | --- |"]
    for i, field in enumerate(message.field):
        kind = _type_name(field, maps)
        repeated = field.label == descriptor_pb2.FieldDescriptorProto.LABEL_REPEATED
        if repeated and not kind.startswith("map<"):
            kind = f"repeated {kind}"
        lines.append(f"| `{field.name}` | {kind} | {comments.get((*path, _FIELD, i), '')} |")
    lines.append("")
    for i, enum in enumerate(message.enum_type):
        _render_enum(enum, (*path, _NESTED_ENUM, i), comments, f"{full_name}.{enum.name}", lines)
    for i, nested in enumerate(message.nested_type):
        if not nested.options.map_entry:
            _render_message(nested, (*path, _NESTED, i), comments, f"{full_name}.{nested.name}", lines)


def render(proto: Path = PROTO_DIR / "joshua.proto") -> str:
    file = _descriptor_set(proto)
    comments = _comments(file)
    lines = [
        "# Config reference",
        "",
        "Generated from `proto/joshua.proto` by `python -m joshua.config.reference`; a test keeps it in sync.",
        "Hydra YAML under `conf/` uses the same field names (`_target_` maps to `target`).",
        "",
        "## Enums",
        "",
    ]
    for i, enum in enumerate(file.enum_type):
        _render_enum(enum, (_ENUM, i), comments, enum.name, lines)
    lines += ["## Messages", ""]
    by_name = {m.name: (i, m) for i, m in enumerate(file.message_type)}
    order = ["SystemConfig", *[m.name for m in file.message_type if m.name != "SystemConfig"]]
    for name in order:
        i, message = by_name[name]
        _render_message(message, (_MESSAGE, i), comments, name, lines)
    return "\n".join(lines).rstrip() + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=REFERENCE_PATH)
    args = parser.parse_args(argv)
    args.out.write_text(render())
    print(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
