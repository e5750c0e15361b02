"""Entry points: compose (Hydra) or load (.pbtxt) → finalize → write system_config.pbtxt → dispatch.

`infer.py`, `train.py`, `record.py` and `./run.sh` are thin wrappers around `main`. A `--config
FILE.pbtxt` argument bypasses Hydra and runs the preset as written; anything else is Hydra's.
"""

from __future__ import annotations

import logging
import sys
import time
from collections.abc import Callable
from pathlib import Path

from joshua.config import (
    SYSTEM_CONFIG_FILENAME,
    ConfigError,
    compile_config,
    finalize,
    load_pbtxt,
    save_pbtxt,
)
from joshua.config.compose import CONF_DIR, register_resolvers
from joshua.proto import joshua_pb2

log = logging.getLogger("joshua")

SystemConfig = joshua_pb2.SystemConfig
OperationMode = joshua_pb2.OperationMode
ENTRY_CONFIG = {  # operation mode → Hydra entry config
    joshua_pb2.AI_INFERENCE: "infer",
    joshua_pb2.TRAINING: "train",
    joshua_pb2.DATA_COLLECTION: "record",
}


def _run_inference(config: SystemConfig) -> object:
    from joshua.inference import run_inference

    return run_inference(config)


def _run_training(config: SystemConfig) -> object:
    from joshua.train.trainer import run_training

    return run_training(config)


def _run_recording(config: SystemConfig) -> object:
    from joshua.data.recorder import run_recording

    return run_recording(config)


RUNNERS: dict[int, Callable[[SystemConfig], object]] = {
    joshua_pb2.AI_INFERENCE: _run_inference,
    joshua_pb2.TRAINING: _run_training,
    joshua_pb2.DATA_COLLECTION: _run_recording,
}


def setup_logging(level: str = "INFO") -> None:
    from rich.logging import RichHandler

    logging.basicConfig(
        level=level or "INFO",
        format="%(name)s: %(message)s",
        handlers=[RichHandler(show_path=False, rich_tracebacks=False)],
        force=True,
    )


def dispatch(config: SystemConfig) -> object:
    """Run whatever the config's operation_mode says."""
    runner = RUNNERS.get(config.operation_mode)
    if runner is None:
        raise ConfigError(
            f"operation_mode {OperationMode.Name(config.operation_mode)} has no runner; "
            f"runnable: {', '.join(OperationMode.Name(m) for m in RUNNERS)}"
        )
    return runner(config)


def run_config(config: SystemConfig, output_dir: str | Path) -> object:
    """Finalize, write `<output_dir>/system_config.pbtxt` (the run's source of truth), dispatch."""
    config = finalize(config)
    config.run.output_dir = str(output_dir)
    path = save_pbtxt(config, Path(output_dir) / SYSTEM_CONFIG_FILENAME)
    log.info("config: %s", path)
    return dispatch(config)


def run_pbtxt(path: str | Path) -> object:
    config = load_pbtxt(path)
    setup_logging(config.run.log_level)
    name = config.run.name or Path(path).stem
    output_dir = Path(config.run.output_dir or f"outputs/{name}/{time.strftime('%Y-%m-%d_%H-%M-%S')}")
    return run_config(config, output_dir)


def _hydra_main(config_name: str) -> int:
    import hydra
    from hydra.core.hydra_config import HydraConfig
    from omegaconf import DictConfig

    register_resolvers()
    result: dict[str, object] = {}

    @hydra.main(config_path=str(CONF_DIR), config_name=config_name, version_base="1.3")
    def app(cfg: DictConfig) -> object:
        setup_logging(cfg.get("run", {}).get("log_level", "INFO"))
        try:
            outcome = run_config(compile_config(cfg), HydraConfig.get().runtime.output_dir)
        except ConfigError as err:
            log.error("config error: %s", err)
            result["code"] = 2
            return None
        return getattr(outcome, "objective", None)  # sweepers (Optuna) read a float

    app()
    return int(result.get("code", 0))


def main(argv: list[str] | None = None, config_name: str = "infer") -> int:
    """`--config FILE` runs a .pbtxt (any operation mode); otherwise Hydra composes `config_name`."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if "--config" in argv or any(a.startswith("--config=") for a in argv):
        if "--config" in argv:
            i = argv.index("--config")
            if i + 1 >= len(argv):
                print("error: --config needs a .pbtxt path", file=sys.stderr)
                return 2
            path, rest = argv[i + 1], argv[:i] + argv[i + 2 :]
        else:
            arg = next(a for a in argv if a.startswith("--config="))
            path, rest = arg.split("=", 1)[1], [a for a in argv if a != arg]
        if rest:
            print(f"error: --config takes no other arguments (got {rest}); edit the .pbtxt", file=sys.stderr)
            return 2
        try:
            run_pbtxt(path)
        except ConfigError as err:
            print(f"config error: {err}", file=sys.stderr)
            return 2
        return 0
    sys.argv = [sys.argv[0], *argv]
    return _hydra_main(config_name)
