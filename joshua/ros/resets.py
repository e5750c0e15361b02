"""Episode resets as the inference node sees them: what it holds belongs to the episode before.

A robot that runs episodes announces each one on `ai.model.episode_topic` (std_msgs/String of JSON
with an integer "episode"; the sim robot's `robot.sim.episode_topic` by default). When the episode
changes, the arm is back at home and the scene is new, but the node still holds the last episode:
a chunked policy's queued actions (ACT's 100-action chunk plays for 3.3 s of a 6 s episode), the
motion guard's last command, the cached camera frames, and possibly a model call in flight on them.
Acting on any of these replays the old episode's motion on the new scene. So the node compares
the `epoch` it last acted in with this one: on a change it drops the queue and limits the next step
from the measured position, discards a result computed before the reset, and waits for inputs
observed after `since`.
"""

from __future__ import annotations

import json
import logging
import threading
from collections.abc import Callable
from typing import Any

from joshua.ros import qos as rosqos
from joshua.ros.diagnostics import Throttle

log = logging.getLogger("joshua.ros.inference")


def episode_status(data: str) -> dict[str, Any]:
    """A status message as a dict whose "episode" is an integer, or ValueError saying why not.

    Strict, because the message comes off the network: a float (1.5, Infinity, NaN), a bool or a
    numeric string is refused rather than coerced; `int(Infinity)` would raise OverflowError in the
    subscription callback, and a deeply nested payload RecursionError, neither of which the
    executor may see.
    """
    try:
        status = json.loads(data)
    except RecursionError:
        raise ValueError("nested too deeply to parse") from None
    except ValueError as err:  # json.JSONDecodeError
        raise ValueError(f"not JSON: {err}") from None
    if not isinstance(status, dict) or "episode" not in status:
        raise ValueError('not a JSON object with "episode"')
    episode = status["episode"]
    if isinstance(episode, bool) or not isinstance(episode, int):
        raise ValueError(f'"episode" is {episode!r}; expected an integer')
    return status


class EpisodeResets:
    """The episode topic's subscription (executor thread) and the reset epoch the cycle checks.

    `lock` is held while the episode changes; the cycle holds it from its last epoch check to the
    publish, so no command computed for an old episode goes out once a reset has been seen.
    """

    def __init__(self, node: Any, topic: str, *, clock: Callable[[], float], throttle: Throttle):
        from std_msgs.msg import String

        self.topic = topic
        self.lock = threading.Lock()
        self.epoch = 0  # episode changes seen
        self.episode: int | None = None
        # node-clock time the current episode was seen to start: inputs observed before it (the
        # oldest stamp or receipt of the required ones, NodeInputs.observed_at) show the last episode
        self.since = float("-inf")
        self._now = clock
        self._throttle = throttle
        node.create_subscription(String, topic, self._on_status, rosqos.command_qos())

    def _on_status(self, msg: Any) -> None:
        try:
            episode = episode_status(msg.data)["episode"]
        except ValueError as err:
            if self._throttle(f"episode:{self.topic}") is not None:
                log.warning("unreadable episode status on %s (%s): %r", self.topic, err, msg.data[:200])
            return
        with self.lock:
            if episode == self.episode:
                return
            self.episode, self.epoch, self.since = episode, self.epoch + 1, self._now()
        log.info("episode %d on %s: the queued actions and the inputs before it are dropped", episode, self.topic)
