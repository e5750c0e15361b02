"""The motion guard: what stands between a model's output and the robot. Pure numpy, no rclpy.

Every command the inference node (or the dry run) sends passes three rules, in this order:

1. **Well-formed output** (`validate_output`): the model returned a mapping with `actions` of shape
   exactly (action_dim,) and, optionally, `action_chunk` of shape (T, action_dim), T >= 1, both of a
   real numeric dtype and finite. Anything else (a string, a ragged list, a (3, 7) array under
   `actions`, complex or object arrays, NaN) raises `BadOutput` with the reason; the caller counts
   and skips it. Nothing is reshaped or guessed.
2. **Position limits**: each value is clipped to `robot.joints[].lower/upper` (joints marked
   `unlimited` are not clipped). A command that needed clipping is counted.
3. **Step limits**: each joint moves at most `max_velocity × dt` from where it was last commanded,
   where dt is the time since that command capped at the control period (so neither a burst of
   commands nor a long pause allows more than `max_velocity`). At start, and after the node stops
   commanding for a reason that may have let the robot move (stale inputs, a hung model), the
   reference is the *measured* position instead. A trajectory is limited point by point, each point
   against the previous one over the difference of their time_from_start, the first against the
   current reference over its own time_from_start; the next trajectory starts from the previous
   one evaluated at the time it is sent. A command that needed limiting is counted.

`RateCap` is the publish-rate cap (a token bucket at control_rate_hz): a trigger flood cannot
make the node publish faster than its control rate, while ordinary jitter passes.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from joshua.proto import joshua_pb2

_REAL_KINDS = "fiu"  # float, signed and unsigned int; bool, complex, str, object are refused


class BadOutput(ValueError):
    """A model output the guard refuses; `reason` is one line for logs, counters and diagnostics."""

    def __init__(self, reason: str):
        super().__init__(reason)
        self.reason = reason


def _array(value, key: str) -> np.ndarray:
    try:
        array = np.asarray(value)
    except Exception as err:  # ragged nested lists, objects numpy cannot stack
        raise BadOutput(f"{key} is not an array ({type(value).__name__}: {err})") from None
    if array.dtype.kind not in _REAL_KINDS:
        raise BadOutput(f"{key} has dtype {array.dtype} ({type(value).__name__}); expected real numbers")
    return array.astype(np.float64, copy=False)


def validate_output(output, action_dim: int) -> tuple[np.ndarray, np.ndarray | None]:
    """(actions (D,), chunk (T, D) or None) in float64, or BadOutput naming what is wrong."""
    if not isinstance(output, Mapping):
        raise BadOutput(f"model output must be a dict with 'actions', got {type(output).__name__}")
    if "actions" not in output:
        raise BadOutput(f"model output has no 'actions' (keys: {sorted(map(str, output))})")
    actions = _array(output["actions"], "actions")
    if actions.shape != (action_dim,):
        hint = "; a chunk goes under action_chunk as (T, action_dim)" if actions.ndim > 1 else ""
        raise BadOutput(f"actions shape {actions.shape}: expected ({action_dim},), one value per joint{hint}")
    if not np.all(np.isfinite(actions)):
        raise BadOutput("non-finite action (NaN/inf)")
    chunk = None
    if output.get("action_chunk") is not None:
        chunk = _array(output["action_chunk"], "action_chunk")
        if chunk.ndim != 2 or chunk.shape[0] < 1 or chunk.shape[1] != action_dim:
            raise BadOutput(f"action_chunk shape {chunk.shape}: expected (T, {action_dim}) with T >= 1")
        if not np.all(np.isfinite(chunk)):
            raise BadOutput("non-finite action (NaN/inf) in action_chunk")
    return actions, chunk


@dataclass
class Limited:
    """One guarded command: the positions to send and what the guard had to do to them."""

    positions: np.ndarray  # (D,) or (T, D) for a trajectory
    clipped: bool  # some value was outside the position limits
    limited: bool  # some step exceeded max_velocity × dt
    max_step: float  # largest |step| of any joint in this command (rad or m), after limiting


class MotionLimiter:
    """Position clip + per-joint step limit against the last command (or the measured position)."""

    def __init__(
        self,
        lower: np.ndarray,
        upper: np.ndarray,
        max_velocity: np.ndarray,
        period_s: float,
    ):
        self.lower = np.asarray(lower, dtype=np.float64)
        self.upper = np.asarray(upper, dtype=np.float64)
        velocity = np.asarray(max_velocity, dtype=np.float64)
        self.max_velocity = np.where(velocity > 0, velocity, np.inf)
        self.period_s = float(period_s)
        self.velocity_limited = bool(np.any(np.isfinite(self.max_velocity)))
        # The reference: a piecewise-linear path of commanded positions over time (one knot for a
        # single position command, 1 + T knots for a trajectory); None = take the measured position.
        self._times: np.ndarray | None = None
        self._knots: np.ndarray | None = None
        self._sent_at = 0.0  # when the last command went out

    @classmethod
    def from_config(cls, config: joshua_pb2.SystemConfig) -> MotionLimiter:
        joints = config.robot.joints
        dim = config.ai.model.action_dim or len(joints)
        rate = config.ai.model.control_rate_hz or 30.0
        if not len(joints):
            inf = np.full(dim, np.inf)
            return cls(-inf, inf, np.zeros(dim), 1.0 / rate)
        return cls(*joint_limits(config.robot), np.array([j.max_velocity for j in joints]), 1.0 / rate)

    def reset(self) -> None:
        """Forget the last command: the next one is limited from the measured position."""
        self._times = self._knots = None

    def reference(self, now: float, measured: np.ndarray | None) -> np.ndarray | None:
        """Where the robot was last told to be at `now` (measured when nothing was commanded)."""
        if self._knots is None:
            return None if measured is None else np.asarray(measured, dtype=np.float64)
        if len(self._knots) == 1 or now <= self._times[0]:
            return self._knots[0]
        if now >= self._times[-1]:
            return self._knots[-1]
        return np.array([np.interp(now, self._times, self._knots[:, j]) for j in range(self._knots.shape[1])])

    def _clip(self, target: np.ndarray) -> tuple[np.ndarray, bool]:
        clipped = np.clip(target, self.lower, self.upper)
        return clipped, bool(np.any(clipped != target))

    def _step(self, reference: np.ndarray, target: np.ndarray, dt: float) -> tuple[np.ndarray, bool]:
        budget = self.max_velocity * dt
        stepped = np.clip(target, reference - budget, reference + budget)
        return stepped, bool(np.any(stepped != target))

    def command(self, target: np.ndarray, now: float, measured: np.ndarray | None) -> Limited | None:
        """Guard one position command sent at `now`. None: velocity limits are configured but there
        is neither a previous command nor a measured position to limit the step from."""
        target, clipped = self._clip(np.asarray(target, dtype=np.float64))
        reference = self.reference(now, measured)
        if reference is None:
            if self.velocity_limited:
                return None
            self._times, self._knots, self._sent_at = np.array([now]), target[None], now
            return Limited(target, clipped, False, 0.0)
        dt = self.period_s
        if self._knots is not None:
            dt = min(max(now - self._sent_at, 0.0), self.period_s)
        stepped, limited = self._step(reference, target, dt)
        # a measured position outside the limits must not pull the command out with it
        stepped = np.clip(stepped, self.lower, self.upper)
        self._times, self._knots, self._sent_at = np.array([now]), stepped[None], now
        return Limited(stepped, clipped, limited, float(np.max(np.abs(stepped - reference), initial=0.0)))

    def trajectory(
        self, points: np.ndarray, times_from_start: np.ndarray, now: float, measured: np.ndarray | None
    ) -> Limited | None:
        """Guard a (T, D) trajectory whose point i is reached `times_from_start[i]` after `now`."""
        points = np.asarray(points, dtype=np.float64)
        times = np.asarray(times_from_start, dtype=np.float64)
        points, clipped = self._clip(points)
        reference = self.reference(now, measured)
        if reference is None:
            if self.velocity_limited:
                return None
            reference = points[0]
        out = np.empty_like(points)
        limited = False
        previous, previous_time, max_step = reference, 0.0, 0.0
        for i, point in enumerate(points):
            stepped, hit = self._step(previous, point, max(times[i] - previous_time, 0.0))
            stepped = np.clip(stepped, self.lower, self.upper)
            limited |= hit
            max_step = max(max_step, float(np.max(np.abs(stepped - previous), initial=0.0)))
            out[i], previous, previous_time = stepped, stepped, times[i]
        self._times = np.concatenate([[now], now + times])
        self._knots = np.vstack([reference[None], out])
        self._sent_at = now
        return Limited(out, clipped, limited, max_step)


def joint_limits(robot: joshua_pb2.RobotConfig) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) per joint; ±inf where a joint is `unlimited` or a bound is unset."""
    lower = np.array([j.lower if j.HasField("lower") and not j.unlimited else -np.inf for j in robot.joints])
    upper = np.array([j.upper if j.HasField("upper") and not j.unlimited else np.inf for j in robot.joints])
    return lower, upper


class RateCap:
    """Token bucket at `rate_hz` holding at most `burst` tokens: over any window W at most
    W × rate_hz + burst admissions, while a tick up to (burst − 1) periods early still passes."""

    def __init__(self, rate_hz: float, burst: float = 2.0):
        self.period_s = 1.0 / rate_hz
        self.burst = burst
        self._tokens = burst
        self._last: float | None = None

    def admit(self, now: float) -> bool:
        if self._last is not None:
            self._tokens = min(self.burst, self._tokens + (now - self._last) / self.period_s)
        self._last = now
        if self._tokens >= 1.0 - 1e-9:
            self._tokens -= 1.0
            return True
        return False
