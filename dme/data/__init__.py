"""Data model and datasets (see :mod:`dme.data.types` and :mod:`dme.data.dataset`)."""

from dme.data.dataset import DATASET_NAMES, Dataset, load_dataset
from dme.data.types import (
    DataError,
    Demonstration,
    Gripper,
    Instruction,
    Manual,
    Pair,
    Part,
    Scene,
    Trajectory,
    Waypoint,
)

__all__ = [
    "DATASET_NAMES",
    "DataError",
    "Dataset",
    "Demonstration",
    "Gripper",
    "Instruction",
    "Manual",
    "Pair",
    "Part",
    "Scene",
    "Trajectory",
    "Waypoint",
    "load_dataset",
]
