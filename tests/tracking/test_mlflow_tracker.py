"""MlflowTracker against a real sqlite store: params within MLflow's limits, statuses, batching."""

from __future__ import annotations

import pytest
from mlflow import MlflowClient

from joshua.proto import joshua_pb2
from joshua.tracking.mlflow_tracker import (
    MAX_KEY,
    MAX_PARAM_VALUE,
    TRUNCATED,
    MlflowTracker,
    fit_param,
    flatten,
)


def tracking(tmp_path, experiment="unit") -> joshua_pb2.TrackingConfig:
    return joshua_pb2.TrackingConfig(backend="mlflow", uri=f"sqlite:///{tmp_path / 'mlflow.db'}", experiment=experiment)


def test_flatten_and_fit_param():
    flat = flatten({"a": {"b": [1, {"c": "x"}], "d": {}}, "e": True})
    assert flat == {"a.b.0": 1, "a.b.1.c": "x", "a.d": {}, "e": True}
    key, value = fit_param("k" * 300, "v" * 7000)
    assert len(key) == MAX_KEY and key.endswith("k")
    assert len(value) == MAX_PARAM_VALUE and value.endswith(TRUNCATED)


def test_run_logs_params_metrics_tags_and_finishes(tmp_path):
    config = tracking(tmp_path)
    with MlflowTracker(config, run_name="unit-run", tags={"task": "reach"}) as tracker:
        tracker.log_params({"ai": {"training": {"ppo": {"learning_rate": 3e-4}}}, "long": "x" * 7000})
        tracker.log_params({f"p{i}": i for i in range(250)})  # more than one batch of 100
        for step in range(5):
            tracker.log_metrics({"return": step * 1.5, "sps": 1000.0}, step=step)
        artifact = tmp_path / "note.txt"
        artifact.write_text("hello")
        tracker.log_artifact(artifact)
        run_id = tracker.run_id
    client = MlflowClient(tracking_uri=config.uri)
    run = client.get_run(run_id)
    assert run.info.status == "FINISHED"
    assert run.data.params["ai.training.ppo.learning_rate"] == "0.0003"
    assert run.data.params["long"].endswith(TRUNCATED)
    assert run.data.params["p249"] == "249"
    assert run.data.tags["task"] == "reach" and "git.commit" in run.data.tags and "host" in run.data.tags
    history = client.get_metric_history(run_id, "return")
    assert [m.step for m in history] == [0, 1, 2, 3, 4] and history[-1].value == 6.0
    assert [a.path for a in client.list_artifacts(run_id)] == ["note.txt"]


def test_exception_marks_failed_with_error_tag_and_ctrl_c_marks_killed(tmp_path):
    config = tracking(tmp_path)
    with pytest.raises(RuntimeError), MlflowTracker(config) as failed:
        raise RuntimeError("diverged: NaN loss")
    with pytest.raises(KeyboardInterrupt), MlflowTracker(config) as killed:
        raise KeyboardInterrupt
    client = MlflowClient(tracking_uri=config.uri)
    assert client.get_run(failed.run_id).info.status == "FAILED"
    assert client.get_run(failed.run_id).data.tags["error"] == "RuntimeError: diverged: NaN loss"
    assert client.get_run(killed.run_id).info.status == "KILLED"
    runs = client.search_runs([client.get_experiment_by_name("unit").experiment_id])
    assert all(r.info.status != "RUNNING" for r in runs)


def test_sequential_runs_in_one_process_never_collide(tmp_path):
    config = tracking(tmp_path)
    ids = []
    for _ in range(3):
        with MlflowTracker(config) as tracker:
            tracker.log_metrics({"x": 1.0}, step=0)
            ids.append(tracker.run_id)
    assert len(set(ids)) == 3
