"""Hydra callback that makes a multirun sweep one MLflow parent run with a nested run per job.

The parent run id is written into the sweep directory (`mlflow_parent_run_id`), where every job
finds it from its own output dir. That works for every launcher — sequential in one process,
joblib worker processes, SLURM (submitit) or Ray workers sharing the filesystem — without any
environment propagation.
"""

from __future__ import annotations

import atexit
import logging
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

from joshua.config import dict_to_message
from joshua.proto import joshua_pb2
from joshua.tracking.mlflow_tracker import PARENT_RUN_FILE, MlflowTracker

log = logging.getLogger(__name__)


class MlflowSweepCallback(Callback):
    def __init__(self) -> None:
        self.parent: MlflowTracker | None = None
        self.failed_jobs = 0

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        selected = OmegaConf.select(config, "ai.tracking")
        if selected is None:
            return
        tracking = dict_to_message(OmegaConf.to_container(selected, resolve=True), joshua_pb2.TrackingConfig())
        if tracking.backend != "mlflow":
            return
        sweep_dir = Path(config.hydra.sweep.dir)
        sweep_dir.mkdir(parents=True, exist_ok=True)
        overrides = " ".join(config.hydra.overrides.task)
        self.parent = MlflowTracker(
            tracking,
            run_name=f"sweep {sweep_dir.name}",
            tags={"sweep": "true", "sweep.dir": str(sweep_dir), "sweep.overrides": overrides},
        )
        (sweep_dir / PARENT_RUN_FILE).write_text(self.parent.run_id + "\n")
        atexit.register(self._kill_if_unfinished)  # Ctrl-C skips on_multirun_end
        log.info("sweep parent mlflow run %s", self.parent.run_id)

    def on_job_end(self, config: DictConfig, job_return: Any, **kwargs: Any) -> None:
        from hydra.core.utils import JobStatus

        if job_return is not None and job_return.status == JobStatus.FAILED:
            self.failed_jobs += 1

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        if self.parent is not None:
            self.parent.finish("FAILED" if self.failed_jobs else "FINISHED",
                               error=f"{self.failed_jobs} job(s) failed" if self.failed_jobs else None)

    def _kill_if_unfinished(self) -> None:
        """Hydra skips on_multirun_end when a job raised or the sweep was interrupted."""
        if self.parent is not None and not self.parent.finished:
            if self.failed_jobs:
                self.parent.finish("FAILED", error=f"{self.failed_jobs} job(s) failed")
            else:
                self.parent.finish("KILLED", error="sweep ended before on_multirun_end")
