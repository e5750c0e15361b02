"""In-process compiles of the training tests use the session's JAX compilation cache
(JOSHUA_JAX_CACHE, set in tests/conftest.py), as run_training and the train.py subprocesses do:
a program one test compiled (a reset, an init, an update of the same shapes) loads for the next
test, on this worker or another, instead of compiling again."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session", autouse=True)
def session_compilation_cache():
    from joshua.train.trainer import enable_compilation_cache

    return enable_compilation_cache()
