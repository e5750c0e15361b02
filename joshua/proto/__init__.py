"""Generated protobuf code for proto/joshua.proto (regenerate: python -m joshua.proto.generate)."""
