"""Data model and datasets (see :mod:`dme.data.types` and :mod:`dme.data.dataset`, :mod:`dme.data.loading`)."""

from dme.data.dataset import Dataset
from dme.data.loading import DATASET_NAMES, load_dataset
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
