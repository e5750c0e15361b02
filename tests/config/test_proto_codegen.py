"""The committed generated code must be exactly what proto/joshua.proto compiles to."""

from __future__ import annotations

from joshua.proto.generate import OUTPUT_DIR, generate


def test_generated_code_matches_proto(tmp_path):
    fresh = generate(tmp_path)
    assert [p.name for p in fresh] == ["joshua_pb2.py", "joshua_pb2.pyi"]
    for path in fresh:
        committed = (OUTPUT_DIR / path.name).read_text()
        assert committed == path.read_text(), (
            f"joshua/proto/{path.name} is stale: run `python -m joshua.proto.generate`"
        )


def test_config_reference_matches_proto():
    from joshua.config.reference import REFERENCE_PATH, render

    assert REFERENCE_PATH.read_text() == render(), (
        "docs/config_reference.md is stale: run `python -m joshua.config.reference`"
    )
