"""Red-team rows (bench/redteam.py) as tests, so the table and the tests cannot disagree: config and
run rows are `infer.py --config` in a real subprocess (exit codes as a user sees them), node rows a
real InferenceNode on a private ROS 2 domain beside the table's harness robot."""

from __future__ import annotations

import pytest

pytest.importorskip("rclpy")

from bench import redteam  # noqa: E402

pytestmark = pytest.mark.ros

CASES = {case.name: case for case in redteam.CASES}


@pytest.fixture(scope="module", autouse=True)
def _wire():
    yield
    redteam.close_wire()  # the node rows share one rclpy context; its spin thread must stop first


@pytest.mark.parametrize(
    "name",
    [
        "thread_crash_exit_code",  # exit 3 + summary.fatal, not exit 0 with model_errors 0
        "ragged_output_full_run",  # runs its whole duration, bad outputs counted (was: thread died, exit 0)
        "self_feeding_joint_states",  # exit 2 naming output_topic and input_topics[0].name
        "joint_without_limits",  # exit 2 naming the joint
        "unknown_operation_mode",
        "unknown_model_class",  # exit 2 naming ai.model.target (was: UnboundLocalError in run_node's cleanup)
        "episode_unreadable",  # no reset from 1.5, true, "2"; Infinity and 100k brackets do not reach the executor
        "episode_flood",  # a reset every 10 ms: each command a bounded step from the measured position
    ],
)
def test_red_team_row_behaves_safely(name, tmp_path):
    case = CASES[name]
    outcome = case.run(tmp_path)
    assert case.check(outcome), f"{name}: expected {case.expect}; got rc={outcome.exit_code}: {outcome.outcome}"


def test_the_table_has_at_least_40_rows_and_unique_names():
    names = [case.name for case in redteam.CASES]
    assert len(names) >= 40 and len(set(names)) == len(names)
