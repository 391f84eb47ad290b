"""Test and benchmark helpers: a deterministic stand-in for ``dme.model.checkpoint.LoadedModel``.

:class:`LinearModel` has the same interface the builder and the service use (``pair_inputs``, ``embed_pairs``,
``embed_trajectories``) with fixed random linear maps, so artifact, service and client tests run in
milliseconds without training. A "checkpoint" of it is a directory holding ``linear_model.json``; load it with
:func:`load_linear_model` (pass it as ``model_loader``). The real model is exercised by the end-to-end tests
that train a tiny checkpoint.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from dme.data.dataset import Dataset
from dme.data.types import Demonstration, Instruction, Pair, Part, Trajectory

GRID = 8  # cells per axis of the stand-in's occupancy histogram
HALF = 0.125  # metres: the grid covers the 25 cm cube around the part-frame origin
VOCAB = 64
DIM = 25
CONFIG_FILE = "linear_model.json"


class LinearModel:
    def __init__(self, seed: int = 0, dim: int = DIM) -> None:
        rng = np.random.default_rng(seed)
        self.seed = seed
        self.dim = dim
        self.W_p = rng.normal(size=(GRID**3, dim)).astype(np.float32) / np.sqrt(GRID**3)
        self.W_l = rng.normal(size=(VOCAB, dim)).astype(np.float32) / np.sqrt(VOCAB)
        self.W_t = rng.normal(size=(150, dim)).astype(np.float32) / np.sqrt(150)

    def pair_inputs(
        self,
        points_and_tokens: tuple[np.ndarray, Sequence[str]] | None = None,
        *,
        points: np.ndarray | None = None,
        tokens: Sequence[str] | None = None,
        scene_points: np.ndarray | None = None,
        sensor_origin: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """(1, 512) occupancy histogram, (1, 64) hashed bag of words (the same call shapes as LoadedModel)."""
        if points_and_tokens is not None:
            points, tokens = points_and_tokens
        assert points is not None and tokens is not None
        pts = np.asarray(points, np.float64)
        idx = np.floor((pts + HALF) / (2 * HALF / GRID)).astype(np.int64)
        ok = np.all((idx >= 0) & (idx < GRID), axis=1)
        flat = np.ravel_multi_index(idx[ok].T, (GRID,) * 3) if ok.any() else np.zeros(0, np.int64)
        pc = np.bincount(flat, minlength=GRID**3).astype(np.float32)
        pc /= max(1.0, float(pc.max()))
        bow = np.zeros(VOCAB, np.float32)
        for t in tokens:
            bow[sum(t.encode()) % VOCAB] += 1.0
        return pc[None], bow[None]

    def trajectory_inputs(self, vectors: np.ndarray) -> np.ndarray:
        return np.asarray(vectors, np.float32).reshape(-1, 150)

    def embed_pairs(self, pc: np.ndarray, bow: np.ndarray) -> np.ndarray:
        return (np.asarray(pc, np.float32) @ self.W_p + np.asarray(bow, np.float32) @ self.W_l).astype(np.float32)

    def embed_trajectories(self, traj150: np.ndarray) -> np.ndarray:
        return (np.asarray(traj150, np.float32) @ self.W_t).astype(np.float32)

    def save(self, directory: Path | str) -> Path:
        d = Path(directory)
        d.mkdir(parents=True, exist_ok=True)
        (d / CONFIG_FILE).write_text(json.dumps({"seed": self.seed, "dim": self.dim}))
        return d


def load_linear_model(directory: Path | str) -> LinearModel:
    cfg = json.loads((Path(directory) / CONFIG_FILE).read_text())
    return LinearModel(int(cfg["seed"]), int(cfg["dim"]))


# ---- a tiny hand-made dataset (no generator needed) --------------------------------------------------------

INSTRUCTIONS = ("pull the handle", "push the button", "turn the knob", "lift the lid")


def random_trajectory(rng: np.random.Generator, n: int) -> Trajectory:
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    g = np.zeros(n, np.int8)
    g[n // 2 :] = 1
    return Trajectory(g, rng.normal(scale=0.05, size=(n, 3)), q)


def tiny_dataset(n_pairs: int = 8, demos_per_pair: int = 3, seed: int = 0) -> Dataset:
    rng = np.random.default_rng(seed)
    pairs, demos, folds = [], [], {}
    for p in range(n_pairs):
        obj = f"obj{p // 2:02d}"
        folds[obj] = 1 + (p // 2) % 5
        part = Part(f"part_{p}", rng.normal(scale=0.03, size=(200, 3)).astype(np.float32))
        pairs.append(Pair(p, obj, Instruction(INSTRUCTIONS[p % len(INSTRUCTIONS)]), part=part, part_name=part.name))
        for d in range(demos_per_pair):
            demos.append(Demonstration(f"d{p}_{d}", p, random_trajectory(rng, int(rng.integers(3, 9)))))
        demos.append(Demonstration(f"expert{p}", p, random_trajectory(rng, 5), expert=True))
    return Dataset("tiny", folds, pairs, demos)


def build_tiny_artifact(out: Path | str, seed: int = 0, model_seed: int = 3, segments: bool = True) -> dict:
    """Build a published artifact of :func:`tiny_dataset` with a :class:`LinearModel` (milliseconds)."""
    from index_builder.builder import BuildConfig, build_artifact

    out = Path(out)
    ckpt = LinearModel(model_seed).save(out.parent / f".{out.name}-ckpt")
    return build_artifact(
        BuildConfig(str(ckpt), segments=segments), out, load_linear_model, dataset=tiny_dataset(seed=seed)
    )


LINEAR_LOADER = "index_builder.testing:load_linear_model"
