"""The guarded model call every inference driver shares, and the statistics it counts.

The ROS 2 node (`joshua.ros.inference_node`) and the dry run (`joshua.inference.run_dry`) call the
same `run_cycle` (the model call and the output check, one guarded region) and fill the same
`CycleStats`, so the rules and the printed summary are identical whichever way the pipeline is
driven (docs/safety.md). Nothing here imports rclpy.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from joshua.models.base import ModelBase
from joshua.models.observation import Observation
from joshua.ros.guard import BadOutput, validate_output

log = logging.getLogger(__name__)


@dataclass
class CycleStats:
    """Counters and latencies (seconds) of one inference run, summarised at the end."""

    cycles: int = 0
    actions_published: int = 0
    skipped: int = 0
    dropped_nonfinite: int = 0
    model_errors: int = 0
    latencies: list[float] = field(default_factory=list)
    skip_reasons: dict[str, int] = field(default_factory=dict)
    # The motion guard (docs/safety.md); always in the summary, so a clean run shows its zeros.
    rejected_messages: int = 0         # malformed input messages dropped before reaching the model
    stale_inputs: int = 0              # cycles skipped before the model: a required input missing or too old
    stale_after_inference: int = 0     # results discarded: the observation was too old when the model returned
    bad_outputs: int = 0               # model outputs refused: wrong type / shape / dtype, NaN (see skip reasons)
    model_timeouts: int = 0            # model calls past model_deadline_ms (the late result is discarded)
    step_limited: int = 0              # commands where some joint's step was cut to max_velocity × dt
    position_clipped: int = 0          # commands where some value was clipped to the joint limits
    max_step: float = 0.0              # largest per-joint step of any published command (rad or m)
    # Filled by the ROS 2 node (joshua.ros.inference_node); shown in the summary only when non-zero.
    chunk_actions_expired: int = 0     # queued chunk actions dropped: their observation passed max_chunk_age_ms
    rate_capped: int = 0               # triggers / commands held back by the control_rate_hz cap
    no_reference: int = 0              # commands refused: no measured joint position to limit the first step from
    missed_ticks: int = 0              # timer ticks lost because a cycle overran the control period
    chunk_actions_discarded: int = 0   # queued chunk actions replaced by a newer chunk / dropped on stale input
    episode_resets: int = 0            # new episodes seen on ai.model.episode_topic (the node halted for each)
    reset_waits: int = 0               # cycles that waited for inputs observed after an episode reset
    reset_discarded: int = 0           # model results discarded: the episode changed while the model ran
    input_latencies: list[float] = field(default_factory=list)  # trigger message stamp → action published
    fatal: str = ""                    # why the run failed (crashed inference thread); "" = it did not
    # How the task went, where the sim says (joshua.inference.task_metrics): goal distance
    # at the first command / the end / its minimum, and episodes judged on robot.sim.episode_topic.
    task: dict[str, float | int] = field(default_factory=dict)

    def skip(self, reason: str) -> None:
        self.skipped += 1
        self.skip_reasons[reason] = self.skip_reasons.get(reason, 0) + 1

    def percentile_ms(self, q: float) -> float:
        return float(np.percentile(self.latencies, q) * 1e3) if self.latencies else float("nan")

    def summary(self) -> dict[str, float | int | str]:
        summary: dict[str, float | int | str] = {
            "cycles": self.cycles,
            "actions": self.actions_published,
            "skipped": self.skipped,
            "dropped_nonfinite": self.dropped_nonfinite,
            "model_errors": self.model_errors,
            "latency_p50_ms": round(self.percentile_ms(50), 4),
            "latency_p99_ms": round(self.percentile_ms(99), 4),
        }
        for key in (
            "rejected_messages", "stale_inputs", "stale_after_inference", "bad_outputs", "model_timeouts",
            "step_limited", "position_clipped",
        ):
            summary[key] = getattr(self, key)
        summary["max_step"] = round(self.max_step, 6)
        for key in (
            "chunk_actions_expired", "rate_capped", "no_reference", "missed_ticks",
            "chunk_actions_discarded", "episode_resets", "reset_waits", "reset_discarded",
        ):
            if getattr(self, key):
                summary[key] = getattr(self, key)
        if self.input_latencies:
            summary["input_to_publish_p50_ms"] = round(float(np.percentile(self.input_latencies, 50) * 1e3), 4)
            summary["input_to_publish_p99_ms"] = round(float(np.percentile(self.input_latencies, 99) * 1e3), 4)
        summary.update(self.task)
        if self.fatal:
            summary["fatal"] = self.fatal
        return summary

    def print_summary(self, title: str = "inference summary") -> None:
        from rich.console import Console
        from rich.table import Table

        table = Table(title=title)
        table.add_column("metric")
        table.add_column("value", justify="right")
        for key, value in self.summary().items():
            table.add_row(key, f"{value}")
        for reason, count in self.skip_reasons.items():
            table.add_row(f"skipped: {reason}", str(count))
        Console().print(table)


@dataclass
class CycleOutput:
    """A model result that passed `validate_output`: (D,) actions and, for chunked models, (T, D)."""

    actions: np.ndarray
    chunk: np.ndarray | None
    seconds: float  # how long the model call took


def run_cycle(
    model: ModelBase,
    action_dim: int,
    observation: Observation,
    stats: CycleStats,
    on_error: Callable[[BaseException], None] | None = None,
) -> CycleOutput | None:
    """One cycle: forward and output check in one guarded region, counted. None: nothing to send.

    A model exception is counted in `stats.model_errors` and passed to `on_error` (default: logged
    with its traceback), so a node can throttle its logging of a model that fails every cycle. A
    malformed output (`joshua.ros.guard.validate_output`) is counted in `stats.bad_outputs` with its
    reason in `skip_reasons`. Only what is not an `Exception` (KeyboardInterrupt, SystemExit) escapes.
    """
    start = time.perf_counter()
    stats.cycles += 1
    try:
        output = model.forward(observation)
        actions, chunk = validate_output(output, action_dim)
    except BadOutput as bad:
        stats.bad_outputs += 1
        stats.dropped_nonfinite += "non-finite" in bad.reason
        stats.skip(bad.reason)
        return None
    except Exception as err:  # a model bug must not stop the robot's node; it is logged and counted
        stats.model_errors += 1
        if on_error is None:
            log.exception("model forward failed (cycle %d)", stats.cycles)
        else:
            on_error(err)
        return None
    seconds = time.perf_counter() - start
    stats.latencies.append(seconds)
    return CycleOutput(actions, chunk, seconds)
