"""Entry points: compose (Hydra) or load (.pbtxt) → finalize → write system_config.pbtxt → dispatch.

`infer.py`, `train.py`, `record.py`, `eval.py` and `./run.sh` are thin wrappers around `main`. A
`--config FILE.pbtxt` argument bypasses Hydra and runs the preset, with `field.path=value` overrides
applied to the loaded message; anything else is Hydra's. `--help` prints a short usage;
`--help-config` is Hydra's own help with the whole composed config, `--hydra-help` Hydra's options.
"""

from __future__ import annotations

import contextlib
import io
import logging
import os
import sys
from collections.abc import Callable
from pathlib import Path

from google.protobuf.descriptor import FieldDescriptor

from joshua.config import (
    SYSTEM_CONFIG_FILENAME,
    ConfigError,
    compile_config,
    finalize,
    load_pbtxt,
    save_pbtxt,
)
from joshua.config.compile import check_fields, closest
from joshua.config.compose import CONF_DIR, register_resolvers
from joshua.config.paths import (
    check_checkpoint_paths,
    check_devices,
    check_endpoints,
    check_run_dirs,
    continues,
    fresh_run_dir,
    holds_run,
)
from joshua.config.removed import check_overrides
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
    from joshua.recording import run_recording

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


# Start-up lines every launch prints that say nothing about this run: optional accelerator
# back ends that are absent here (warp, TPU), and per-episode codec chatter. Shown with
# run.log_level=DEBUG.
_HARMLESS_LOGGERS = {
    "jax._src.xla_bridge": logging.ERROR,        # "Unable to initialize backend 'tpu'" on every CPU/GPU start
    "jax._src.cloud_tpu_init": logging.ERROR,
    "warp": logging.ERROR,
    "libav": logging.ERROR,
    "torchcodec": logging.ERROR,
    "datasets": logging.WARNING,                 # "JAX version ... available"
    "diffusers": logging.ERROR,                  # "Flax classes are deprecated" from schedulers LeRobot builds
    "lerobot.configs.video": logging.WARNING,    # "Using video codec: ..." per camera per episode
    "lerobot.datasets.video_utils": logging.WARNING,
    "PIL": logging.WARNING, "matplotlib": logging.WARNING, "urllib3": logging.WARNING,
    "fsspec": logging.WARNING, "s3fs": logging.WARNING, "botocore": logging.WARNING,
    "git.cmd": logging.WARNING, "numexpr": logging.WARNING,
}
_HARMLESS_WARNINGS = (r".*torchcodec.*", r".*[Ww]arp.*", r".*TPU.*", r".*video decoding.*pyav.*")


def _quiet_known_noise(level: str) -> None:
    import warnings

    if logging.getLevelName(level) == logging.DEBUG:
        return
    for name, floor in _HARMLESS_LOGGERS.items():
        logging.getLogger(name).setLevel(floor)
    for pattern in _HARMLESS_WARNINGS:
        warnings.filterwarnings("ignore", message=pattern)
    # SVT-AV1 (LeRobot's default video codec) prints its banner and settings for every episode it
    # encodes; 1 = errors only. FFmpeg's own log through PyAV likewise.
    os.environ.setdefault("SVT_LOG", "1")
    os.environ.setdefault("DIFFUSERS_VERBOSITY", "error")  # diffusers sets its own level when first imported
    with contextlib.suppress(ImportError):
        import av.logging

        av.logging.set_level(av.logging.ERROR)


class _DropLines(io.TextIOBase):
    """A stdout that drops lines starting with `prefixes` and passes the rest through."""

    def __init__(self, target, prefixes: tuple[str, ...]):
        self.target, self.prefixes, self._buffer = target, prefixes, ""

    def write(self, text: str) -> int:
        self._buffer += text
        *lines, self._buffer = self._buffer.split("\n")
        for line in lines:
            if not line.startswith(self.prefixes):
                self.target.write(line + "\n")
        return len(text)

    def flush(self) -> None:
        if self._buffer and not self._buffer.startswith(self.prefixes):
            self.target.write(self._buffer)
        self._buffer = ""
        self.target.flush()


def _import_quietly(module: str) -> None:
    """Import `module` now, without the lines MJX prints when the optional `warp` back end is
    absent ("Failed to import warp: ..."): a CPU/GPU run never uses it. Only where it is installed
    and not imported yet."""
    import importlib.util

    if module in sys.modules or importlib.util.find_spec(module.split(".")[0]) is None:
        return
    quiet = _DropLines(sys.stdout, ("Failed to import warp", "Failed to import mujoco_warp"))
    with contextlib.redirect_stdout(quiet), contextlib.suppress(Exception):
        importlib.import_module(module)
    quiet.flush()


def setup_logging(level: str = "INFO") -> None:
    """Rich output on a terminal; plain `LEVEL name: message` lines (no ANSI codes) when the output is
    a pipe or a file, so logs read the same in CI, `tee` and `less`."""
    level = (level or "INFO").upper()
    if sys.stderr.isatty():
        from rich.logging import RichHandler

        handler: logging.Handler = RichHandler(show_path=False, rich_tracebacks=False)
        fmt = "%(name)s: %(message)s"
    else:
        handler = logging.StreamHandler(sys.stderr)
        fmt = "%(asctime)s %(levelname)-7s %(name)s: %(message)s"
    logging.basicConfig(level=level, format=fmt, datefmt="%H:%M:%S", handlers=[handler], force=True)
    _quiet_known_noise(level)


def dispatch(config: SystemConfig) -> object:
    """Run whatever the config's operation_mode says."""
    runner = RUNNERS.get(config.operation_mode)
    # PPO training imports MJX anyway; the other runs (LeRobot training, eval.py, infer.py) do not,
    # and do not pay its ~3 s import here
    quiet = logging.getLevelName((config.run.log_level or "INFO").upper()) != logging.DEBUG
    mjx_training = config.operation_mode == joshua_pb2.TRAINING and config.ai.training.backend != "lerobot"
    if quiet and mjx_training:
        _import_quietly("mujoco.mjx")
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
    check_devices(config)
    check_endpoints(config)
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


def _parse_value(text: str, field: FieldDescriptor, path: str) -> object:
    """The command-line text of one override as the JSON value `field` takes: strings as written
    (so `checkpoint=007` stays a string), everything else through YAML (true, 3, 1e-4, [a, b])."""
    import yaml

    if field.type == FieldDescriptor.TYPE_STRING and not field.is_repeated:
        return text[1:-1] if len(text) >= 2 and text[0] == text[-1] and text[0] in "'\"" else text
    try:
        value = yaml.safe_load(text) if text else ""
    except yaml.YAMLError as err:
        raise ConfigError(f"{path}={text}: not a value ({err.problem})") from err
    if field.type in (FieldDescriptor.TYPE_DOUBLE, FieldDescriptor.TYPE_FLOAT) and isinstance(value, str):
        with contextlib.suppress(ValueError):  # YAML 1.1 reads 1e-4 (no dot) as a string
            value = float(value)
    return value


def apply_overrides(config: SystemConfig, overrides: list[str]) -> SystemConfig:
    """Set `field.path=value` overrides on a loaded SystemConfig, in order (proto field names, as
    in the .pbtxt; map entries as `ai.data_store.metadata.task=...`). ConfigError names the field
    that is unknown (with the closest valid one) or the value it does not take."""
    from google.protobuf import json_format

    for item in overrides:
        key, sep, text = item.partition("=")
        key = key.lstrip("+")
        if not sep or not key:
            raise ConfigError(f"override {item!r}: expected field.path=value (e.g. ai.model.device=cpu)")
        parts = key.split(".")
        message, descriptor, walked = config, config.DESCRIPTOR, ""
        for i, name in enumerate(parts):
            field = descriptor.fields_by_name.get(name)
            here = f"{walked}.{name}" if walked else name
            if field is None:
                names = [f.name for f in descriptor.fields]
                raise ConfigError(f"unknown field {here!r} in {descriptor.name}{closest(name, names)}; "
                                  f"valid fields: {', '.join(names)}")
            last = i == len(parts) - 1
            is_map = field.message_type is not None and field.message_type.GetOptions().map_entry
            if (field.message_type is not None and field.message_type.full_name == "google.protobuf.Struct"
                    and not field.is_repeated and not last):  # free-form (custom_params): any key, YAML value
                import yaml

                entry = ".".join(parts[i + 1:])
                try:
                    getattr(message, name)[entry] = yaml.safe_load(text) if text else ""
                except (yaml.YAMLError, ValueError, TypeError) as err:
                    raise ConfigError(f"{key}={text}: not a value a Struct holds ({err})") from err
                break
            if is_map and not last:  # the rest is the entry's key, dots and all (client_kwargs.endpoint_url)
                entry = ".".join(parts[i + 1:])
                value = _parse_value(text, field.message_type.fields_by_name["value"], key)
                check_fields({name: {entry: value}}, descriptor, walked)
                getattr(message, name)[entry] = value
                break
            if last or field.is_repeated or field.message_type is None:
                if not last:
                    raise ConfigError(f"{key}: {here} is a {'list' if field.is_repeated else 'value'}, not a "
                                      "message; a repeated field is set whole (e.g. "
                                      f"{here}=[...]) or edited in the .pbtxt")
                value = _parse_value(text, field, key)
                check_fields({name: value}, descriptor, walked)
                message.ClearField(name)
                try:
                    json_format.ParseDict({name: value}, message)
                except json_format.ParseError as err:
                    raise ConfigError(f"{key}={text}: {err}") from err
                break
            message, descriptor, walked = getattr(message, name), field.message_type, here
    return config


def run_pbtxt(path: str | Path, resume: str = "", overrides: list[str] | None = None) -> object:
    """Run a .pbtxt in a fresh run dir, after `overrides` (`field.path=value`, see apply_overrides);
    `resume` (or the file's ai.training.resume) pointing into the recorded run dir continues that
    run in place."""
    config = apply_overrides(load_pbtxt(path), list(overrides or []))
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
    try:  # a renamed key (backend.learning_rate): Hydra's own error would only say it is not in the config
        check_overrides(sys.argv[1:])
    except ConfigError as err:
        print(f"config error: {err}", file=sys.stderr)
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
    if "-h" in argv or "--help" in argv:
        print(usage(config_name))
        return 0
    if "--help-config" in argv:  # Hydra's stock help: the groups and the whole composed config
        argv = ["--help" if a == "--help-config" else a for a in argv]
    elif "--config" in argv or any(a.startswith("--config=") for a in argv):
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
        flags = [a for a in rest if a.startswith("-")]
        if len(resume) > 1 or flags:
            print(f"error: after --config FILE only field.path=value overrides and one resume=<run dir> are "
                  f"taken (got {flags or resume}); Hydra's flags apply without --config", file=sys.stderr)
            return 2
        try:
            run_pbtxt(path, resume[0].split("=", 1)[1] if resume else "",
                      [a for a in rest if not a.startswith("resume=")])
        except ConfigError as err:
            print(f"config error: {err}", file=sys.stderr)
            return 2
        return 0
    sys.argv = [sys.argv[0], *argv]
    return _hydra_main(config_name)


# What each entry point is for, and three commands that run as written (the README's and docs').
_USAGE = {
    "infer": ("infer.py", "Run a model against a robot (the simulated arm by default) through the ROS 2 node.",
              ["python infer.py                                    # random noise → sim arm, 10 s, video",
               "python infer.py model=ppo_policy ai.model.checkpoint=outputs/train_reach/<run>",
               "python infer.py --config conf/presets/sim_random_noise.pbtxt run.duration_s=5"],
              "docs/ros.md, docs/config.md"),
    "train": ("train.py", "Train a policy (PPO on MJX by default; backend=lerobot fine-tunes LeRobot policies).",
              ["python train.py experiment=reach_quick              # CPU-sized reach, a few minutes",
               "python train.py task=reach algo.learning_rate=3e-4 seed=1",
               "python train.py --config outputs/train_reach/<run>/system_config.pbtxt resume=outputs/..."],
              "docs/training.md, docs/lerobot_finetune.md, docs/tracking.md"),
    "record": ("record.py", "Record teleoperated episodes from a robot into a dataset.",
               ["python record.py                                   # sim arm, scripted teleop → LeRobot",
                "python record.py data_store=parquet ai.data_store.num_episodes=5",
                "python record.py ai.data_store.teleop=keyboard ai.data_store.auto_start=false"],
               "docs/data_collection.md"),
    "eval": ("eval.py", "Closed-loop evaluation: N episodes of a model against the simulated robot.",
             ["python eval.py model=random_noise ai.evaluation.episodes=2",
              "python eval.py model=ppo_pick_place ai.model.checkpoint=<run dir> ai.evaluation.episodes=100",
              "python eval.py --config outputs/eval/<run>/system_config.pbtxt ai.evaluation.seed=1"],
             "docs/evaluation.md"),
}


def _groups(config_name: str) -> list[tuple[str, list[str]]]:
    """The config groups `config_name`'s defaults list names, with the options under conf/."""
    import yaml

    entry = yaml.safe_load((CONF_DIR / f"{config_name}.yaml").read_text()) or {}
    groups = []
    for item in entry.get("defaults", []):
        if not isinstance(item, dict):
            continue
        name = next(iter(item)).removeprefix("optional ").strip()
        folder = CONF_DIR / name
        if folder.is_dir():
            groups.append((name, sorted(p.stem for p in folder.glob("*.yaml"))))
    return groups


def usage(config_name: str) -> str:
    """The short `--help` text of an entry point."""
    script, what, examples, docs = _USAGE.get(config_name, _USAGE["infer"])
    lines = [f"usage: python {script} [group=option ...] [field.path=value ...]",
             f"       python {script} --config FILE.pbtxt [field.path=value ...]", "", what, "",
             "config groups (conf/<group>/<option>.yaml):"]
    lines += [f"  {name:<14} {', '.join(options)}" for name, options in _groups(config_name)]
    lines += ["", "examples:", *(f"  {e}" for e in examples), "",
              "options:",
              "  --config FILE.pbtxt   run a SystemConfig as written (conf/presets/, or a run's",
              "                        system_config.pbtxt); overrides after it use proto field paths",
              "  --help-config         Hydra's help with the whole composed config",
              "  --hydra-help          Hydra's own options (-m sweeps, --cfg job, hydra.run.dir=...)",
              "  run.log_level=DEBUG   show the start-up lines hidden by default", "",
              f"docs: README.md, {docs}"]
    return "\n".join(lines)
