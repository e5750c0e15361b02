"""`TrainResult`: what every training backend returns to `joshua.train.trainer.run_training`.

Its own module so a backend (`joshua.train.lerobot_finetune`) can return one without importing the
dispatcher that imports it.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class TrainResult:
    """What a run produced; `objective` is what sweepers maximise (final mean episode return, or
    the deterministic evaluation's return where one ran)."""

    objective: float
    env_steps: int
    run_dir: str
    checkpoint: str | None
    history: list[dict[str, float]] = field(default_factory=list)
    videos: list[str] = field(default_factory=list)
    sps: float = 0.0
    best_checkpoint: str | None = None   # checkpoints/best (the highest eval return), with evaluation on
