"""Exit codes as a user sees them: `infer.py --config` in a real subprocess, through the red-team
table's own rows (bench/redteam.py), so the table and the tests cannot disagree."""

from __future__ import annotations

import pytest

pytest.importorskip("rclpy")

from bench import redteam  # noqa: E402

pytestmark = pytest.mark.ros

CASES = {case.name: case for case in redteam.CASES}


@pytest.mark.parametrize(
    "name",
    [
        "thread_crash_exit_code",  # exit 3 + summary.fatal, not exit 0 with model_errors 0
        "ragged_output_full_run",  # runs its whole duration, bad outputs counted (was: thread died, exit 0)
        "self_feeding_joint_states",  # exit 2 naming output_topic and input_topics[0].name
        "joint_without_limits",  # exit 2 naming the joint
        "unknown_operation_mode",
    ],
)
def test_infer_subprocess_outcome(name, tmp_path):
    case = CASES[name]
    outcome = case.run(tmp_path)
    assert case.check(outcome), f"{name}: expected {case.expect}; got rc={outcome.exit_code}: {outcome.outcome}"


def test_the_table_has_at_least_40_rows_and_unique_names():
    names = [case.name for case in redteam.CASES]
    assert len(names) >= 40 and len(set(names)) == len(names)
