import numpy as np

from dme.evaluation.tsne import gripper_pattern


def test_gripper_pattern_names_state_changes() -> None:
    assert gripper_pattern(np.array([0, 0, 1, 1, 0], np.int8)) == "open>closed>open"
    assert gripper_pattern(np.array([2, 2, 2], np.int8)) == "holding"
    assert gripper_pattern(np.array([1], np.int8)) == "closed"
