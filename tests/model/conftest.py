"""A tiny dataset with a known answer: three motions, each tied to a word and a grid pattern.

Every pair's instruction names its motion ("push", "pull", "turn") and its grid lights one region per motion;
its crowd demos are noisy copies of the motion's prototype. Δ is a stand-in for DTW-MT (cheap): demos of one
motion are 0–4 apart, of different motions 30–40.
"""

from __future__ import annotations

import numpy as np
import pytest

from dme.data.dataset import Dataset
from dme.data.types import Demonstration, Instruction, Pair, Part, Scene, Trajectory
from dme.evaluation.protocol import FoldSplit, ProtocolConfig, make_splits

MOTIONS = ("push", "pull", "turn")
DIRECTIONS = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])


def _trajectory(motion: int, rng: np.random.Generator) -> Trajectory:
    t = np.linspace(0.0, 0.1, 6)[:, None]
    pos = t * DIRECTIONS[motion] + rng.normal(0, 0.002, (6, 3))
    quat = np.tile([0.0, 0.0, 0.0, 1.0], (6, 1))
    grip = np.array([0, 0, 1, 1, 1, 0]) if motion == 1 else np.zeros(6, int)
    return Trajectory(grip.astype(np.int8), pos, quat)


def tiny_dataset(
    n_objects: int = 15, pairs_per_object: int = 2, demos_per_pair: int = 3, seed: int = 0, with_parts: bool = False
) -> Dataset:
    """Grids only (like the real pack), or ``with_parts``: part point clouds in scenes (like synthetic data)."""
    rng = np.random.default_rng(seed)
    folds, pairs, demos, scenes = {}, [], [], {}
    pid = 0
    for o in range(n_objects):
        obj = f"obj{o:03d}"
        folds[obj] = o % 5 + 1
        for _ in range(pairs_per_object):
            m = int(rng.integers(3))
            grid = rng.random((10, 10, 10)).astype(np.float32) * 0.1
            grid[3 * m : 3 * m + 3, :, :] += 1.0
            filler = rng.choice(["the", "handle", "lever", "slowly", "gently", "knob", "a"], size=3).tolist()
            instruction = Instruction(f"{MOTIONS[m]} {' '.join(filler)}")
            if with_parts:
                k = len([p for p in pairs if p.object_id == obj])
                frame = np.eye(4)
                frame[:3, 3] = [0.3 * k, 0.0, 0.5]
                local = rng.normal(0, 0.01, (200, 3)) + 0.03 * DIRECTIONS[m]
                part = Part(f"part_{k + 1}", local, frame)
                pairs.append(Pair(pid, obj, instruction, part=part, part_name=part.name, motion=MOTIONS[m]))
            else:
                pairs.append(Pair(pid, obj, instruction, grid=grid, motion=MOTIONS[m]))
            for k in range(demos_per_pair):
                demos.append(Demonstration(f"{pid}:{k}", pid, _trajectory(m, rng)))
            pid += 1
        if with_parts:
            own = [p for p in pairs if p.object_id == obj]
            pts = [p.part.points + p.part.frame[:3, 3] for p in own if p.part is not None]
            wall = np.c_[rng.uniform(-0.2, 0.6, (500, 1)), np.full((500, 1), 0.08), rng.uniform(0.4, 0.6, (500, 1))]
            labels = np.concatenate([np.full(len(x), i) for i, x in enumerate(pts)] + [np.full(500, -2)])
            scenes[obj] = Scene(
                obj, np.concatenate([*pts, wall]), labels, tuple(p.part_name or "" for p in own), np.array([0, -1, 0.5])
            )
    return Dataset("tiny-parts" if with_parts else "tiny", folds, pairs, demos, scenes=scenes)


def encoding_dtw(ds: Dataset, seed: int = 0) -> np.ndarray:
    """A stand-in for DTW-MT: 0–4 within a motion, 30–40 across motions, symmetric, zero diagonal."""
    rng = np.random.default_rng(seed)
    motion = np.array([MOTIONS.index(ds.pair_by_id[d.pair_id].motion) for d in ds.demos])
    n = len(motion)
    noise = rng.random((n, n))
    noise = (noise + noise.T) / 2
    d = np.where(motion[:, None] == motion[None, :], 4.0 * noise, 30.0 + 10.0 * noise)
    np.fill_diagonal(d, 0.0)
    d.setflags(write=False)
    return d


@pytest.fixture(scope="session")
def tiny_splits() -> list[FoldSplit]:
    ds = tiny_dataset()
    return make_splits(ds, ProtocolConfig(seed=0, val_fraction=0.1), encoding_dtw(ds))


@pytest.fixture(scope="session")
def tiny_part_split() -> FoldSplit:
    ds = tiny_dataset(with_parts=True)
    return make_splits(ds, ProtocolConfig(seed=0, val_fraction=0.1, folds=(1,)), encoding_dtw(ds))[0]


@pytest.fixture(scope="session")
def tiny_split(tiny_splits: list[FoldSplit]) -> FoldSplit:
    return tiny_splits[0]
