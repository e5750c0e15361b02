"""Credentials in the config are used but written nowhere: a real `train.py` run with a real MLflow
store leaves no byte of them in any file (system_config.pbtxt, .hydra/, checkpoint metadata, the
MLflow database and its artifacts); a reloaded pbtxt takes them from the environment instead."""

from __future__ import annotations

from pathlib import Path

import pytest

from joshua.config import load_pbtxt, save_pbtxt
from joshua.config.compose import compose_system_config
from joshua.config.secrets import REDACTED, redact_config, secret_fields
from tests.train.test_config_safety import TINY, run

KEY_ID = "AKIAIOSFODNN7EXAMPLE"
SECRET = "wJalrXUtnFEMI-K7MDENG-bPxRfiCYEXAMPLEKEY"
DB_PASSWORD = "hunter2-db-password"
SECRET_OPTIONS = [f"+ai.data_store.storage.options.key={KEY_ID}", f"+ai.data_store.storage.options.secret={SECRET}",
                  "+ai.data_store.storage.options.profile=default"]


def files_containing(root: Path, needles: list[str]) -> list[str]:
    hits = []
    for path in root.rglob("*"):
        if path.is_file():
            data = path.read_bytes()
            hits += [f"{path}: {n}" for n in needles if n.encode() in data]
    return hits


@pytest.mark.slow
def test_no_credential_reaches_any_written_file(tmp_path):
    store = tmp_path / "mlflow.db"
    proc = run("train.py", *[o for o in TINY if o != "tracking=none"], "algo.total_timesteps=1024",
               f"tracking.uri=sqlite:///{store}", *SECRET_OPTIONS, f"hydra.run.dir={tmp_path / 'run'}",
               cwd=tmp_path, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert store.is_file() and (tmp_path / "run" / "checkpoints" / "latest").is_file()
    assert files_containing(tmp_path, [KEY_ID, SECRET]) == []
    written = load_pbtxt(tmp_path / "run" / "system_config.pbtxt")  # REDACTED options are dropped on load
    assert dict(written.ai.data_store.storage.options) == {"profile": "default"}
    assert "storage.options.secret holds a credential" in " ".join((proc.stdout + proc.stderr).split())


def test_redaction_covers_options_uris_and_token_shaped_values(tmp_path):
    config = compose_system_config("record", ["data_store=lerobot_s3", *SECRET_OPTIONS,
                                              f"+ai.tracking.uri=postgresql://bob:{DB_PASSWORD}@db:5432/mlflow",
                                              "ai.data_store.metadata.operator=hf_abcdefghijklmnopqrstuvwxyz0123"])
    assert sorted(secret_fields(config)) == ["ai.data_store.metadata.operator", "ai.data_store.storage.options.key",
                                             "ai.data_store.storage.options.secret", "ai.tracking.uri"]
    path = save_pbtxt(config, tmp_path / "system_config.pbtxt")
    text = path.read_text()
    assert KEY_ID not in text and SECRET not in text and DB_PASSWORD not in text and "hf_abc" not in text
    assert f"postgresql://bob:{REDACTED}@db:5432/mlflow" in text
    assert config.ai.data_store.storage.options["secret"] == SECRET  # the running config keeps it
    # schema fields named like credentials (a topic's Observation key) are data, not secrets
    infer = compose_system_config("infer", ["model=ppo_policy", "ai.model.checkpoint=x"])
    assert redact_config(infer) == infer
