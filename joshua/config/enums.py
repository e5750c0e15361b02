"""Display names of SystemConfig enum values, for logs, errors and run tags.

Here, below every package that names a model type (the model registry, the ROS node, the tracker),
so none of them imports another for it.
"""

from __future__ import annotations

from joshua.proto import joshua_pb2


def model_type_name(model_type: int) -> str:
    """Enum name, or the number for plugin types outside the proto's enum."""
    try:
        return joshua_pb2.ModelType.Name(model_type)
    except ValueError:
        return str(int(model_type))
