"""Hydra multirun sweeps (jobs in parallel processes, or an Optuna search) tracked in a real
`mlflow server` over HTTP, checked through the REST client,
plus the MLflow UI's run comparison opened in headless Chromium. MLflow as a newcomer expects it:
both checkpoints logged and named, run names that say what ran (the swept values for a sweep's
jobs), a resumed run linked to the run it continues, and experiments marked for model training
(the UI opens on the runs table)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import urllib.parse
from dataclasses import dataclass
from pathlib import Path

import pytest
from mlflow import MlflowClient
from mlflow.entities import Experiment, Run

from joshua.tracking.mlflow_tracker import EXPERIMENT_KIND, EXPERIMENT_KIND_TAG, RUN_ID_FILE
from tests.conftest import REPO_ROOT, TINY_ARM

# The smallest real PPO run: reach, 4 envs, 2 updates of 8 steps (the compile dominates).
TINY = [
    *TINY_ARM,
    "algo.num_envs=4",
    "algo.num_steps=8",
    "algo.total_timesteps=64",
    "algo.num_minibatches=2",
    "algo.update_epochs=1",
    "ai.training.log_interval=1",
]
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


def train(args: list[str], cwd: Path, timeout: float = 900) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(REPO_ROOT / "train.py"), *args],
        cwd=cwd, capture_output=True, text=True, timeout=timeout,
        env={**os.environ, "PYTHONPATH": str(REPO_ROOT)},   # the session's JAX cache (tests/conftest.py)
    )


@dataclass
class Sweep:
    client: MlflowClient
    experiment: Experiment
    parent: Run
    jobs: list[Run]        # the sweep's jobs, nested under `parent`
    resumed: Run           # a later run continuing job 0
    workdir: Path


@pytest.fixture(scope="module")
def sweep(mlflow_server, tmp_path_factory) -> Sweep:
    """A sweep (seed=0,1) of tiny reach runs logged to the server, its two jobs in parallel processes
    (Hydra's joblib launcher), then a run resuming its first job. The seed is a value the compiled
    update takes, where the learning rate is a constant of it: all three runs load one compiled
    program (the session's JAX cache)."""
    workdir = tmp_path_factory.mktemp("sweep")
    tracked = [*TINY, "algo.eval_envs=2", f"tracking.uri={mlflow_server}", "tracking.experiment=sweep_test"]
    result = train(["-m", *tracked, "seed=0,1", "hydra/launcher=joblib", "hydra.launcher.n_jobs=2",
                    f"hydra.sweep.dir={workdir / 'multirun'}"], cwd=workdir)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-5000:]
    result = train([*tracked, "algo.total_timesteps=128", f"resume={workdir / 'multirun' / '0'}",
                    f"hydra.run.dir={workdir / 'resumed'}"], cwd=workdir)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-5000:]
    client = MlflowClient(tracking_uri=mlflow_server)
    experiment = client.get_experiment_by_name("sweep_test")
    runs = client.search_runs([experiment.experiment_id])
    (parent,) = [r for r in runs if r.data.tags.get("sweep") == "true"]
    jobs = [r for r in runs if r.data.tags.get("mlflow.parentRunId") == parent.info.run_id]
    nested = {parent.info.run_id, *(r.info.run_id for r in jobs)}
    (resumed,) = [r for r in runs if r.info.run_id not in nested]
    return Sweep(client, experiment, parent, jobs, resumed, workdir)


@pytest.mark.slow
def test_sweep_is_one_parent_with_a_nested_run_per_job(sweep):
    assert len(sweep.jobs) == 2
    assert all(r.info.status == "FINISHED" for r in [sweep.parent, *sweep.jobs, sweep.resumed])
    assert not (sweep.workdir / "outputs" / "mlflow.db").exists(), "an http URI must not create a local store"


@pytest.mark.slow
def test_each_job_has_params_metrics_tags_and_artifacts(sweep):
    client = sweep.client
    assert sorted(c.data.params["ai.training.seed"] for c in sweep.jobs) == ["0", "1"]
    for child in sweep.jobs:
        params, tags = child.data.params, child.data.tags
        assert params["ai.training.task.name"] == "reach" and params["ai.training.ppo.num_envs"] == "4"
        for tag in ("task", "backend", "git.commit", "git.dirty", "host", "device", "jax.version"):
            assert tag in tags, tag
        assert tags["task"] == "reach" and tags["backend"] == "mjx"
        for metric in ("episode_return", "episode_length", "sps", "loss/policy", "loss/value", "loss/entropy",
                       "loss/approx_kl", "loss/clip_fraction", "learning_rate"):
            history = client.get_metric_history(child.info.run_id, metric)
            assert len(history) == 2, (metric, history)
        assert "final/objective" in child.data.metrics
        assert child.data.metrics["tracking/seconds"] > 0  # the cost is measured in every run
        assert 0 < child.data.metrics["tracking/overhead_fraction"] < 1
        artifacts = {a.path for a in client.list_artifacts(child.info.run_id)}
        assert {"system_config.pbtxt", "hydra", "checkpoints"} <= artifacts, artifacts
        hydra = {a.path for a in client.list_artifacts(child.info.run_id, "hydra")}
        assert "hydra/config.yaml" in hydra and "hydra/overrides.yaml" in hydra


@pytest.mark.slow
def test_the_experiment_opens_on_the_runs_table(sweep):
    assert sweep.experiment.tags.get(EXPERIMENT_KIND_TAG) == EXPERIMENT_KIND == "custom_model_development"


@pytest.mark.slow
def test_best_and_last_checkpoints_are_both_logged_named(sweep):
    for run in [*sweep.jobs, sweep.resumed]:
        logged = {a.path for a in sweep.client.list_artifacts(run.info.run_id, "checkpoints")}
        assert logged == {"checkpoints/last", "checkpoints/best"}, logged
        for name in ("last", "best"):
            files = {Path(a.path).name for a in sweep.client.list_artifacts(run.info.run_id, f"checkpoints/{name}")}
            assert {"state.msgpack", "metadata.json"} <= files, (name, files)
        assert run.data.tags["checkpoint.last"].startswith("step_")


@pytest.mark.slow
def test_run_names_say_what_ran(sweep):
    names = sorted(r.info.run_name for r in [*sweep.jobs, sweep.resumed])
    assert names == ["reach mjx #0 seed=0", "reach mjx #1 seed=1", "reach mjx resumed"], names
    assert not sweep.parent.info.run_name.startswith("train_reach")


@pytest.mark.slow
def test_a_resumed_run_links_to_the_run_it_continues(sweep):
    first_id = (sweep.workdir / "multirun" / "0" / RUN_ID_FILE).read_text().strip()
    assert first_id == next(r.info.run_id for r in sweep.jobs if r.data.params["ai.training.seed"] == "0")
    resumed = sweep.resumed
    assert resumed.data.tags["resumed_from_run"] == first_id
    assert resumed.data.tags["mlflow.parentRunId"] == first_id
    assert (sweep.workdir / "resumed" / RUN_ID_FILE).read_text().strip() == resumed.info.run_id


@pytest.mark.slow
def test_a_run_reproduces_from_its_mlflow_artifact(sweep, tmp_path):
    client = sweep.client
    child = next(r for r in sweep.jobs if r.data.params["ai.training.seed"] == "1")
    local = client.download_artifacts(child.info.run_id, "system_config.pbtxt", str(tmp_path))
    text = Path(local).read_text()
    assert "seed: 1" in text
    # Reproduce without a store: same config, tracking switched off by editing the downloaded file.
    reproduced = tmp_path / "again.pbtxt"
    reproduced.write_text(text.replace('backend: "mlflow"', 'backend: "none"')
                          .replace(child.data.params["run.output_dir"], str(tmp_path / "again")))
    result = train(["--config", str(reproduced)], cwd=tmp_path)
    assert result.returncode == 0, result.stderr[-4000:]
    assert (tmp_path / "again" / "system_config.pbtxt").is_file()
    assert any((tmp_path / "again" / "checkpoints").iterdir())


@pytest.mark.slow
@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (Debian package `chromium`)")
def test_mlflow_ui_compares_the_sweep_runs_in_a_browser(sweep, mlflow_server, tmp_path):
    children = sweep.jobs
    experiment_id = sweep.experiment.experiment_id
    ids = ",".join(f'"{c.info.run_id}"' for c in children)
    url = f"{mlflow_server}/#/compare-runs?runs=[{urllib.parse.quote(ids)}]&experiments=[\"{experiment_id}\"]"
    flags = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
             "--disable-background-networking", "--disable-component-update", "--disable-sync",
             f"--user-data-dir={tmp_path / 'profile'}", "--window-size=1400,1000",
             "--virtual-time-budget=20000"]
    dom = subprocess.run([CHROMIUM, *flags, "--dump-dom", url], capture_output=True, text=True, timeout=180)
    for child in children:
        assert child.info.run_name in dom.stdout, f"{child.info.run_name} not on the compare page"
    screenshot = tmp_path / "mlflow_compare.png"
    subprocess.run([CHROMIUM, *flags, f"--screenshot={screenshot}", url], capture_output=True, timeout=180)
    assert screenshot.stat().st_size > 20_000
    if os.environ.get("JOSHUA_UPDATE_DOCS"):
        shutil.copy(screenshot, REPO_ROOT / "docs" / "mlflow_compare.png")


@pytest.mark.slow
def test_failed_job_is_marked_failed_with_the_error(tmp_path):
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    result = train([*TINY, "ai.training.task.rewards.0.name=no_such_reward", f"tracking.uri={uri}",
                    "tracking.experiment=fail_test"], cwd=tmp_path)
    assert result.returncode != 0
    client = MlflowClient(tracking_uri=uri)
    (run,) = client.search_runs([client.get_experiment_by_name("fail_test").experiment_id])
    assert run.info.status == "FAILED"
    assert "no_such_reward" in run.data.tags["error"]


def test_tracking_none_leaves_no_store_behind(tmp_path):
    result = train([*TINY, "ai.training.task.rewards.0.name=no_such_reward", "tracking=none"], cwd=tmp_path)
    assert result.returncode != 0 and "no_such_reward" in result.stderr + result.stdout
    assert not list(tmp_path.rglob("mlflow.db")) and not list(tmp_path.rglob("mlartifacts"))


@pytest.mark.slow
def test_optuna_sweeper_runs_and_reads_the_objective(tmp_path):
    result = train(
        ["-m", "hparams_search=reach_optuna", "hydra.sweeper.n_trials=2", *TINY, "tracking=none",
         f"hydra.sweep.dir={tmp_path / 'multirun'}"],
        cwd=tmp_path,
    )
    assert result.returncode == 0, result.stderr[-5000:]
    best = (tmp_path / "multirun" / "optimization_results.yaml").read_text()
    assert "best_value" in best and "algo.learning_rate" in best


@pytest.mark.parametrize(("launcher", "target"), [
    ("slurm", "hydra_submitit_launcher.submitit_launcher.SlurmLauncher"),
    ("ray", "hydra_ray_launcher.ray_launcher.RayLauncher"),
    ("joblib", "hydra_joblib_launcher.joblib_launcher.JoblibLauncher"),
])
def test_launcher_configs_compose(launcher, target, tmp_path):
    result = train(["task=reach", f"hydra/launcher={launcher}", "--cfg", "hydra"], cwd=tmp_path, timeout=120)
    assert result.returncode == 0, result.stderr[-3000:]
    assert target in result.stdout
