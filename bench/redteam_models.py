"""Hostile models for the red-team table (bench/redteam.py) and the guard's tests.

Each is a real `ModelBase` a config can name by class path (`ai.model.target:
"bench.redteam_models.BadOutputModel"`), so a case runs through `infer.py` exactly as a user's
broken model would. `custom_params` picks the misbehaviour:

* `BadOutputModel`, `output`: what forward returns (see OUTPUTS), every cycle.
* `SaturatedModel`, `magnitude`: every joint to ±magnitude, alternating: a saturated policy.
* `SlowModel`, `seconds`: sleeps that long, then returns RandomNoise-like actions.
* `HangingModel`, `after`: the first `after` calls are fine, the next blocks until the process ends.
* `CrashModel`: raises a BaseException subclass, which no `except Exception` in a model wrapper
  catches: what a bad C extension or a stray `raise SystemExit` in a library does to the thread.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from joshua.models.base import ModelBase


def _params(model: ModelBase) -> dict:
    return dict(model.config.custom_params) if model.config.HasField("custom_params") else {}


def outputs(dim: int) -> dict:
    """Name → a malformed forward() result for a robot with `dim` joints."""
    return {
        "string": "move the arm",
        "none": None,
        "list_not_dict": [0.0] * dim,
        "no_actions": {"action": np.zeros(dim)},
        "ragged": {"actions": [[0.0, 0.1], [0.2]]},
        "wrong_length": {"actions": np.zeros(dim + 1)},
        "chunk_under_actions": {"actions": np.zeros((3, dim))},
        "scalar": {"actions": 0.5},
        "strings_array": {"actions": np.array(["0.1"] * dim)},
        "complex": {"actions": np.zeros(dim) + 1j},
        "object": {"actions": np.array([0.1, None, 0.2] + [0.0] * (dim - 3), dtype=object)},
        "bool": {"actions": np.ones(dim, dtype=bool)},
        "nan": {"actions": np.full(dim, np.nan)},
        "inf": {"actions": np.full(dim, np.inf)},
        "ragged_chunk": {"actions": np.zeros(dim), "action_chunk": [[0.0] * dim, [0.0]]},
        "chunk_wrong_width": {"actions": np.zeros(dim), "action_chunk": np.zeros((4, dim - 1))},
        "empty_chunk": {"actions": np.zeros(dim), "action_chunk": np.zeros((0, dim))},
        "nan_in_chunk": {"actions": np.zeros(dim), "action_chunk": np.full((4, dim), np.nan)},
    }


class _Base(ModelBase):
    def handle_input(self, observation):
        return {}

    def preprocess_input(self, raw_input):
        return raw_input

    def postprocess_output(self, raw_output):
        return raw_output


class BadOutputModel(_Base):
    def inference(self, processed_input):
        return outputs(self.config.action_dim)[str(_params(self).get("output", "string"))]


class SaturatedModel(_Base):
    """A saturated policy: every joint to ±`magnitude` (beyond any limit), alternating each call."""

    calls = 0

    def inference(self, processed_input):
        self.calls += 1
        sign = 1.0 if self.calls % 2 else -1.0
        return {"actions": np.full(self.config.action_dim, sign * float(_params(self).get("magnitude", 10.0)))}


class SlowModel(_Base):
    def inference(self, processed_input):
        time.sleep(float(_params(self).get("seconds", 3.0)))
        return {"actions": np.zeros(self.config.action_dim)}


class HangingModel(_Base):
    calls = 0

    def inference(self, processed_input):
        self.calls += 1
        if self.calls > int(_params(self).get("after", 0)):
            threading.Event().wait()  # never set: a deadlocked driver or a stuck GPU call
        return {"actions": np.zeros(self.config.action_dim)}


class ThreadKiller(BaseException):
    """Not an Exception: passes every `except Exception` on its way out of the model."""


class CrashModel(_Base):
    def inference(self, processed_input):
        raise ThreadKiller("the model took the inference thread down")
