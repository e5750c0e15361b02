"""Entry points: compose (Hydra) or load (.pbtxt) → finalize → write system_config.pbtxt → dispatch.

`infer.py`, `train.py`, `record.py` and `./run.sh` are thin wrappers around `main`. A `--config
FILE.pbtxt` argument bypasses Hydra and runs the preset as written; anything else is Hydra's.
"""

from __future__ import annotations

import logging
import sys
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
from joshua.config.paths import check_checkpoint_paths, check_run_dirs, continues, fresh_run_dir, holds_run
from joshua.config.secrets import redact_yaml_files, secret_fields
from joshua.proto import joshua_pb2

log = logging.getLogger("joshua")

SystemConfig = joshua_pb2.SystemConfig
OperationMode = joshua_pb2.OperationMode
ENTRY_CONFIG = {  # operation mode → Hydra entry config
    joshua_pb2.AI_INFERENCE: "infer",
    joshua_pb2.TRAINING: "train",
    joshua_pb2.DATA_COLLECTION: "record",
    joshua_pb2.EVALUATION: "eval",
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


def _run_evaluation(config: SystemConfig) -> object:
    from joshua.evaluate import run_evaluation

    return run_evaluation(config)


RUNNERS: dict[int, Callable[[SystemConfig], object]] = {
    joshua_pb2.AI_INFERENCE: _run_inference,
    joshua_pb2.TRAINING: _run_training,
    joshua_pb2.DATA_COLLECTION: _run_recording,
    joshua_pb2.EVALUATION: _run_evaluation,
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
        mode = config.operation_mode
        name = OperationMode.Name(mode) if mode in OperationMode.values() else str(mode)
        raise ConfigError(
            f"operation_mode {name} has no runner; allowed: {', '.join(OperationMode.Name(m) for m in RUNNERS)}"
        )
    return runner(config)


def run_config(config: SystemConfig, output_dir: str | Path) -> object:
    """Finalize, check the paths it reads and writes, write `<output_dir>/system_config.pbtxt` (the
    run's source of truth, secrets redacted), dispatch."""
    config = finalize(config)
    check_run_dirs(config, output_dir)
    check_checkpoint_paths(config)
    for field in secret_fields(config):
        log.warning("%s holds a credential: it is used but written nowhere (REDACTED in system_config.pbtxt and "
                    "the tracker); prefer the environment or fsspec's credential files", field)
    hydra_dir = Path(output_dir) / ".hydra"
    if hydra_dir.is_dir():
        redact_yaml_files(hydra_dir)
    config.run.output_dir = str(output_dir)
    path = save_pbtxt(config, Path(output_dir) / SYSTEM_CONFIG_FILENAME)
    log.info("config: %s", path)
    return dispatch(config)


def run_pbtxt(path: str | Path, resume: str = "") -> object:
    """Run a .pbtxt in a fresh run dir; `resume` (or the file's ai.training.resume) pointing into the
    recorded run dir continues that run in place."""
    config = load_pbtxt(path)
    if resume:
        config.ai.training.resume = resume
    setup_logging(config.run.log_level)
    name = config.run.name or Path(path).stem
    recorded = [d for d in (config.run.output_dir, config.ai.training.output_dir) if d]
    if recorded and (continues(config, recorded[0]) or not holds_run(recorded[0])):
        output_dir = Path(recorded[0])
    else:
        output_dir = fresh_run_dir(name)
        config.run.output_dir = ""
        for old in recorded:
            log.info("%s holds an earlier run; this run writes to %s (resume=%s continues that one)",
                     old, output_dir, old)
    if config.ai.training.output_dir and not continues(config, config.ai.training.output_dir) \
            and holds_run(config.ai.training.output_dir):
        config.ai.training.output_dir = ""
    return run_config(config, output_dir)


def _explicit_run_dir_taken(argv: list[str]) -> str | None:
    """`hydra.run.dir=X` naming a folder that holds another run (Hydra would rewrite its .hydra/ before
    the job starts, so this is checked first): the error line, or None."""
    given = dict(a.split("=", 1) for a in argv if "=" in a and not a.startswith("-"))
    run_dir = given.get("hydra.run.dir")
    resume = given.get("resume") or given.get("ai.training.resume")
    if not run_dir or not holds_run(run_dir):
        return None
    if resume and Path(run_dir).resolve() in (Path(resume).resolve(), *Path(resume).resolve().parents):
        return None
    return (f"run.output_dir (hydra.run.dir) {run_dir!r} already holds a run (it is not empty); a run never "
            f"overwrites another: pick a new folder, or continue that run with resume={run_dir}")


def _hydra_main(config_name: str) -> int:
    import hydra
    from hydra.core.hydra_config import HydraConfig
    from omegaconf import DictConfig

    taken = _explicit_run_dir_taken(sys.argv[1:])
    if taken and "-m" not in sys.argv and "--multirun" not in sys.argv:
        print(f"config error: {taken}", file=sys.stderr)
        return 2

    register_resolvers()
    result: dict[str, object] = {}

    @hydra.main(config_path=str(CONF_DIR), config_name=config_name, version_base="1.3")
    def app(cfg: DictConfig) -> object:
        setup_logging(cfg.get("run", {}).get("log_level", "INFO"))
        try:
            outcome = run_config(compile_config(cfg), HydraConfig.get().runtime.output_dir)
        except ConfigError as err:
            print(f"config error: {err}", file=sys.stderr)  # one line, whatever the terminal width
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
        resume = [a for a in rest if a.startswith("resume=")]
        if len(resume) > 1 or len(rest) > len(resume):
            print(f"error: --config takes only resume=<run dir> besides the file (got {rest}); edit the .pbtxt",
                  file=sys.stderr)
            return 2
        try:
            run_pbtxt(path, resume[0].split("=", 1)[1] if resume else "")
        except ConfigError as err:
            print(f"config error: {err}", file=sys.stderr)
            return 2
        return 0
    sys.argv = [sys.argv[0], *argv]
    return _hydra_main(config_name)
