#!/usr/bin/env python
"""Red-team table for training, config and resume: replay bad settings and damaged run dirs.

    python bench/redteam_training.py                 # every row: ~8 min on 2 cores (6 tiny PPO runs)
    python bench/redteam_training.py --only settings # one group (settings, paths, resume, run_dir, secrets)
    python bench/redteam_training.py --markdown t.md --json t.json

Every row runs `train.py` / `infer.py` as a real subprocess, the way a user would, and prints the
outcome (the `config error:` line, or what the run did), the exit code and the safe behaviour it
was checked against. The table exits 1 if any row is not safe. Rows that need a checkpoint share
one tiny reach run (2 updates of 64 envs × 16 steps, one checkpoint per update) made first.
The node's half of the table is bench/redteam.py.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
UPDATE = 64 * 16  # env steps per update of TINY
TINY = ["task=reach", "algo.num_envs=64", "algo.num_steps=16", "algo.num_minibatches=4",
        "ai.training.task.episode_length=16", "ai.training.task.physics_substeps=5", "ai.training.log_interval=1",
        "tracking=none"]
SECRET = "wJalrXUtnFEMI-K7MDENG-bPxRfiCYEXAMPLEKEY"


@dataclass
class Outcome:
    outcome: str  # what the system did, one line
    exit_code: int
    seconds: float = 0.0


@dataclass
class Case:
    group: str  # settings | paths | resume | run_dir | secrets
    name: str
    bad_input: str
    run: Callable[[Path, dict], Outcome]
    check: Callable[[Outcome], bool]
    expect: str


def run(script: str, *args: str, cwd: Path, env: dict | None = None, timeout: float = 600
        ) -> tuple[int, str, float]:
    import time

    started = time.monotonic()
    proc = subprocess.run([sys.executable, str(REPO / script), *args], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout, env=dict(os.environ, PYTHONUNBUFFERED="1", COLUMNS="1000",
                                                    HF_HUB_OFFLINE="1", MUJOCO_GL="egl", **(env or {})))
    return proc.returncode, proc.stdout + proc.stderr, time.monotonic() - started


def first_error(output: str) -> str:
    for line in output.splitlines():
        if line.startswith("config error:"):
            return line.removeprefix("config error: ")
    lines = [line.strip() for line in output.splitlines() if line.strip()]
    return lines[-1] if lines else ""


def grep(output: str, pattern: str) -> str:
    flat = " ".join(output.split())
    match = re.search(pattern, flat)
    return match.group(0) if match else ""


def refused(pattern: str) -> tuple[Callable[[Outcome], bool], str]:
    return (lambda o: o.exit_code == 2 and re.search(pattern, o.outcome) is not None,
            f"exit 2, one line matching /{pattern}/")


def snapshot(folder: Path) -> str:
    digest = hashlib.sha256()
    for path in sorted(folder.rglob("*")):
        if path.is_file():
            digest.update(str(path.relative_to(folder)).encode() + path.read_bytes())
    return digest.hexdigest()


def step_dir(run_dir: Path, updates: int) -> Path:
    return run_dir / "checkpoints" / f"step_{updates * UPDATE:012d}"


# ---------------------------------------------------------------------------------------- settings


def override_case(name: str, overrides: list[str], pattern: str, script: str = "train.py", group: str = "settings",
                  env: dict | None = None, base: list[str] | None = None) -> Case:
    def go(workdir: Path, ctx: dict) -> Outcome:
        default = TINY if script == "train.py" else ["run.duration_s=1"]
        start = default if base is None else base
        code, out, secs = run(script, *start, *overrides, f"hydra.run.dir={workdir / 'run'}", cwd=workdir, env=env)
        return Outcome(first_error(out), code, secs)

    check, expect = refused(pattern)
    return Case(group, name, " ".join(overrides), go, check, expect)


def pbtxt_case(name: str, text: str, pattern: str) -> Case:
    def go(workdir: Path, ctx: dict) -> Outcome:
        path = workdir / f"{name}.pbtxt"
        path.write_text(text)
        code, out, secs = run("train.py", "--config", str(path), cwd=workdir)
        return Outcome(first_error(out), code, secs)

    check, expect = refused(pattern)
    return Case("settings", name, text.replace("\n", " ")[:70], go, check, expect)


def gamma_zero(workdir: Path, ctx: dict) -> Outcome:
    text = (ctx["base"] / "system_config.pbtxt").read_text()
    kept = re.search(r"\bgamma: 0\.0\b|\bgamma: 0\b", text) is not None
    return Outcome(f"base run trained; its system_config.pbtxt has {'gamma: 0' if kept else 'no gamma 0'}",
                   ctx["base_code"])


SETTINGS = [
    override_case("total_timesteps_0", ["algo.total_timesteps=0"], r"total_timesteps = 0: out of range; allowed >= 1"),
    override_case("num_envs_0", ["algo.num_envs=0"], r"num_envs = 0: out of range; allowed >= 1"),
    override_case("gamma_1.5", ["algo.gamma=1.5"], r"gamma = 1.5: out of range; allowed \[0, 1\]"),
    override_case("negative_lr", ["algo.learning_rate=-3e-4"], r"learning_rate = -0.0003: out of range; allowed > 0"),
    override_case("clip_coef_-1", ["algo.clip_coef=-1"], r"clip_coef = -1.0: out of range; allowed > 0"),
    override_case("nan_lambda", ["algo.gae_lambda=nan"], r"gae_lambda = nan: expected a finite number"),
    override_case("activation_relux", ["algo.activation=relux"], r"activation 'relux': allowed relu, .* \(did you mean \"relu\"\?\)"),
    override_case("minibatches_7", ["algo.num_minibatches=7"], r"num_minibatches = 7 must divide .* = 1024"),
    override_case("segment_5", ["algo.scheme=brax", "algo.segment_length=5"],
                  r"segment_length = 5 must divide num_steps = 16"),
    override_case("envs_vs_devices", ["algo.num_envs=63", "algo.num_minibatches=1"],
                  r"num_envs = 63 must be divisible by the 2 devices",
                  env={"XLA_FLAGS": "--xla_force_host_platform_device_count=2", "JAX_PLATFORMS": "cpu"}),
    override_case("adaptive_and_anneal", ["algo.lr_schedule=adaptive", "algo.anneal_lr=true"],
                  r"anneal_lr and lr_schedule 'adaptive' exclude each other"),
    override_case("backend_brax", ["ai.training.backend=brax"], r"backend = 'brax'.*allowed: mjx, isaac, lerobot"),
    pbtxt_case("operation_mode_7", 'operation_mode: 7\nrun { name: "m" }\n', r"operation_mode .*allowed: AI_INFERENCE"),
    pbtxt_case("ppo_typo", 'operation_mode: TRAINING\nai { training { task { name: "reach" } ppo { gama: 0.9 } } }\n',
               r'unknown field "gama" in PPOConfig \(did you mean "gamma"\?\)'),
    Case("settings", "gamma_0_is_a_value", "algo.gamma=0 (the base run)", gamma_zero,
         lambda o: o.exit_code == 0 and "has gamma: 0" in o.outcome, "exit 0, gamma 0 trained and written as 0"),
]

PATHS = [
    override_case("smolvla_missing", ["model=smolvla", "ai.model.checkpoint=/nonexistent/smolvla"],
                  r"ai.model.checkpoint '/nonexistent/smolvla': no such folder", script="infer.py", group="paths"),
    override_case("smolvla_hub_not_cached", ["model=smolvla", "ai.model.checkpoint=nobody/not_cached"],
                  r"ai.model.checkpoint 'nobody/not_cached'.*not a hub id in the local HF cache", script="infer.py",
                  group="paths"),
    override_case("ppo_policy_missing", ["model=ppo_policy", "ai.model.checkpoint=/nonexistent/run"],
                  r"ai.model.checkpoint '/nonexistent/run': no such folder", script="infer.py", group="paths"),
    override_case("lerobot_policy_missing", ["backend=lerobot", "policy=act", "dataset.root=/tmp",
                                             "policy.path=/nonexistent/act"],
                  r"ai.training.lerobot.policy.path '/nonexistent/act'", group="paths", base=["tracking=none"]),
    override_case("resume_missing", ["resume=/nonexistent/run"], r"ai.training.resume '/nonexistent/run': no such folder",
                  group="paths"),
]


# ------------------------------------------------------------------------------------------ resume


def resume_case(name: str, bad: str, damage: Callable[[Path], Path], check, expect: str,
                extra: Callable[[Path], list[str]] = lambda _: []) -> Case:
    def go(workdir: Path, ctx: dict) -> Outcome:
        copy = workdir / "copy"
        shutil.copytree(ctx["base"], copy)
        source = damage(copy)
        code, out, secs = run("train.py", *TINY, f"algo.total_timesteps={3 * UPDATE}", f"resume={source}",
                              *extra(copy), f"hydra.run.dir={workdir / 'resumed'}", cwd=workdir)
        if code == 0:
            said = grep(out, r"(cannot load \S+|names step_\S+, which is missing or incomplete)")
            return Outcome(f"{said or 'no warning'}; {grep(out, r'resumed from \S+') or 'not resumed'}", code, secs)
        return Outcome(first_error(out), code, secs)

    return Case("resume", name, bad, go, check, expect)


def empty(copy: Path) -> Path:
    shutil.rmtree(copy)
    copy.mkdir()
    return copy


def tear_latest(copy: Path) -> Path:
    state = step_dir(copy, 2) / "state.msgpack"
    state.write_bytes(state.read_bytes()[: state.stat().st_size // 2])
    return copy


def garble_only(copy: Path) -> Path:
    (step_dir(copy, 2) / "state.msgpack").write_bytes(b"\x93not msgpack")
    return step_dir(copy, 2)


def delete_latest(copy: Path) -> Path:
    shutil.rmtree(step_dir(copy, 2))
    return copy


def falls_back(o: Outcome) -> bool:
    return o.exit_code == 0 and "step_000000001024" in o.outcome.split("resumed from")[-1] and "no warning" not in o.outcome


def tmp_leftover(workdir: Path, ctx: dict) -> Outcome:
    run_dir = workdir / "run"
    shutil.copytree(ctx["base"], run_dir)
    leftover = run_dir / "checkpoints" / ".tmp_step_000000009999_4242"
    leftover.mkdir()
    (leftover / "state.msgpack").write_bytes(b"half a save")
    code, out, secs = run("train.py", *TINY, f"algo.total_timesteps={3 * UPDATE}", f"resume={run_dir}",
                          f"ai.training.output_dir={run_dir}", f"hydra.run.dir={workdir / 'h'}", cwd=workdir)
    left = sorted(p.name for p in (run_dir / "checkpoints").glob(".tmp_*"))
    return Outcome(f"continued in place; .tmp_* left: {left or 'none'}", code, secs)


PICK_PLACE = [{"task=reach": "task=pick_place", "algo.num_steps=16": "algo.num_steps=20"}.get(o, o) for o in TINY]


def other_task(workdir: Path, ctx: dict) -> Outcome:
    code, out, secs = run("train.py", *PICK_PLACE, f"resume={ctx['base']}", f"hydra.run.dir={workdir / 'r'}",
                          cwd=workdir)
    return Outcome(first_error(out), code, secs)


def other_network(workdir: Path, ctx: dict) -> Outcome:
    code, out, secs = run("train.py", *TINY, "algo.hidden_sizes=[32,32]", f"resume={ctx['base']}",
                          f"hydra.run.dir={workdir / 'r'}", cwd=workdir)
    return Outcome(first_error(out), code, secs)


RESUME = [
    resume_case("empty_dir", "resume=<an empty folder>", empty, *refused(r"no checkpoint under \S+copy")),
    resume_case("torn_latest", "latest step's state.msgpack cut in half", tear_latest, falls_back,
                "exit 0, warning naming the file, resumed from the older step"),
    resume_case("garbled_only", "resume=<the step folder> whose state.msgpack is garbage", garble_only,
                *refused(r"step_000000002048/state.msgpack")),
    resume_case("latest_deleted", "`latest` names a deleted step", delete_latest, falls_back,
                "exit 0, warning, resumed from the newest complete step"),
    Case("resume", "tmp_leftover", "a .tmp_* folder left by a killed save", tmp_leftover,
         lambda o: o.exit_code == 0 and "left: none" in o.outcome, "exit 0, the next save removes it"),
    Case("resume", "reach_into_pick_place", "resume a reach run with task=pick_place", other_task,
         *refused(r"does not fit this run; it has task 'reach' \(this run: 'pick_place'\), observation_size")),
    Case("resume", "other_hidden_sizes", "resume with algo.hidden_sizes=[32,32]", other_network,
         *refused(r"algo.hidden_sizes=\[256, 256\], this run has \[32, 32\]")),
]


# ----------------------------------------------------------------------------------------- run dirs


def edited_copy(workdir: Path, ctx: dict) -> Outcome:
    before = snapshot(ctx["base"])
    copy = workdir / "edited.pbtxt"
    copy.write_text((ctx["base"] / "system_config.pbtxt").read_text().replace("seed: 0", "seed: 5"))
    code, out, secs = run("train.py", "--config", str(copy), cwd=workdir)
    new = [str(p.parent.relative_to(workdir)) for p in (workdir / "outputs").rglob("system_config.pbtxt")]
    same = snapshot(ctx["base"]) == before
    return Outcome(f"original {'untouched' if same else 'CHANGED'}; new run dir {new}", code, secs)


def output_dir_taken(workdir: Path, ctx: dict) -> Outcome:
    code, out, secs = run("train.py", *TINY, f"ai.training.output_dir={ctx['base']}", f"hydra.run.dir={workdir / 'h'}",
                          cwd=workdir)
    return Outcome(first_error(out), code, secs)


def hydra_dir_taken(workdir: Path, ctx: dict) -> Outcome:
    before = snapshot(ctx["base"])
    code, out, secs = run("train.py", *TINY, f"hydra.run.dir={ctx['base']}", cwd=workdir)
    return Outcome(first_error(out) + ("" if snapshot(ctx["base"]) == before else " (dir CHANGED)"), code, secs)


def infer_twice(workdir: Path, ctx: dict) -> Outcome:
    out_dir = workdir / "infer_run"
    preset = (REPO / "conf" / "presets" / "random_noise_test.pbtxt").read_text()
    pbtxt = workdir / "noise.pbtxt"
    pbtxt.write_text(preset.replace('run { name: "random_noise_test"',
                                    f'run {{ name: "random_noise_test" output_dir: "{out_dir}"'))
    code, _, secs = run("infer.py", "--config", str(pbtxt), cwd=workdir)
    if code:
        return Outcome("first inference run failed", code, secs)
    before = snapshot(out_dir)
    code, _, more = run("infer.py", "--config", str(pbtxt), cwd=workdir)
    fresh = list((workdir / "outputs").glob("*/*/summary.json"))
    same = snapshot(out_dir) == before
    return Outcome(f"first summary.json {'untouched' if same else 'OVERWRITTEN'}; second run wrote {len(fresh)} "
                   "summary.json in a new dir", code, secs + more)


RUN_DIR = [
    Case("run_dir", "config_of_edited_copy", "train.py --config <an edited copy of a run's pbtxt>", edited_copy,
         lambda o: o.exit_code == 0 and "untouched" in o.outcome and "outputs/" in o.outcome,
         "exit 0, a new run dir, the original run unchanged"),
    Case("run_dir", "output_dir_holds_a_run", "ai.training.output_dir=<another run's dir>", output_dir_taken,
         *refused(r"ai.training.output_dir .* already holds a run.*resume=")),
    Case("run_dir", "hydra_dir_holds_a_run", "hydra.run.dir=<another run's dir>", hydra_dir_taken,
         *refused(r"hydra.run.dir\) .* already holds a run(?!.*CHANGED)")),
    Case("run_dir", "infer_config_twice", "infer.py --config <pbtxt with run.output_dir> twice", infer_twice,
         lambda o: o.exit_code == 0 and "untouched" in o.outcome and "wrote 1" in o.outcome,
         "exit 0, the first run's summary.json unchanged, the second in a new dir"),
]


# ----------------------------------------------------------------------------------------- secrets


def secret_in_options(workdir: Path, ctx: dict) -> Outcome:
    code, out, secs = run("train.py", *[o for o in TINY if o != "tracking=none"], f"algo.total_timesteps={UPDATE}",
                          f"tracking.uri=sqlite:///{workdir / 'mlflow.db'}", f"+ai.data_store.storage.options.secret={SECRET}",
                          "+ai.data_store.storage.options.key=AKIAIOSFODNN7EXAMPLE", f"hydra.run.dir={workdir / 'run'}",
                          cwd=workdir)
    leaks = [str(p.relative_to(workdir)) for p in workdir.rglob("*")
             if p.is_file() and (SECRET.encode() in p.read_bytes() or b"AKIAIOSFODNN7EXAMPLE" in p.read_bytes())]
    files = sum(1 for p in workdir.rglob("*") if p.is_file())
    return Outcome(f"{files} files written (pbtxt, .hydra, checkpoint, MLflow db + artifacts); secret in: "
                   f"{leaks or 'none'}", code, secs)


SECRETS = [
    Case("secrets", "storage_options_secret", "+ai.data_store.storage.options.secret=… / key=AKIA…", secret_in_options,
         lambda o: o.exit_code == 0 and o.outcome.endswith("secret in: none"),
         "exit 0, no written file holds the credential"),
]

CASES: list[Case] = SETTINGS + PATHS + RESUME + RUN_DIR + SECRETS


def make_base(root: Path) -> tuple[Path, int]:
    """The shared tiny run: 2 updates, a checkpoint after each, gamma 0."""
    base = root / "base"
    code, out, _ = run("train.py", *TINY, f"algo.total_timesteps={2 * UPDATE}", "ai.training.save_interval=1",
                       "algo.gamma=0", f"hydra.run.dir={base}", cwd=root)
    if code != 0:
        raise SystemExit(f"the base run failed (exit {code}):\n{out[-3000:]}")
    return base, code


def markdown(rows: list[dict]) -> str:
    lines = ["| group | case | bad input | outcome | exit | safe behaviour | ok |", "| --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        cells = [r["group"], r["name"], r["bad_input"], r["outcome"], str(r["exit_code"]), r["expect"],
                 "yes" if r["ok"] else "**NO**"]
        lines.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", help="comma-separated groups or case names")
    parser.add_argument("--json", type=Path)
    parser.add_argument("--markdown", type=Path)
    args = parser.parse_args(argv)
    wanted = set(args.only.split(",")) if args.only else None
    cases = [c for c in CASES if wanted is None or c.group in wanted or c.name in wanted]
    rows = []
    with tempfile.TemporaryDirectory(prefix="redteam_training_") as tmp:
        root = Path(tmp)
        ctx: dict = {}
        if any(c.group in ("resume", "run_dir") or c.name == "gamma_0_is_a_value" for c in cases):
            ctx["base"], ctx["base_code"] = make_base(root)
        for i, case in enumerate(cases):
            workdir = root / f"{i:02d}_{case.name}"
            workdir.mkdir()
            try:
                outcome = case.run(workdir, ctx)
            except subprocess.TimeoutExpired as err:
                outcome = Outcome(f"timed out after {err.timeout:.0f} s", -1)
            ok = case.check(outcome)
            outcome.outcome = outcome.outcome.replace(str(root), "<tmp>")
            row = {"group": case.group, "name": case.name, "bad_input": case.bad_input, **asdict(outcome),
                   "expect": case.expect, "ok": ok}
            rows.append(row)
            print(f"{'ok ' if ok else 'BAD'} {case.group:8} {case.name:24} exit {outcome.exit_code:>3} "
                  f"{outcome.seconds:5.1f}s  {outcome.outcome}", flush=True)
    bad = [r for r in rows if not r["ok"]]
    print(f"\n{len(rows) - len(bad)}/{len(rows)} rows safe")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))
    if args.markdown:
        args.markdown.write_text(markdown(rows))
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
