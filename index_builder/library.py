"""The trajectory library an index searches: crowd demonstrations with their sources, stored without pickle.

Files written by :meth:`Library.save` (both read back bit-identically by :meth:`Library.load`):

* ``library.npz`` — ``ids`` (n,) int64 (the FAISS ids), ``vectors`` (n,150) float32 (the 15-waypoint encoding),
  ``embeddings`` (n,25) float32, and the raw waypoints concatenated: ``raw_offsets`` (n+1,) int64,
  ``raw_gripper`` int8, ``raw_positions`` (·,3) float64, ``raw_orientations`` (·,4) float64 (xyzw);
* ``library.json`` — one record per trajectory: id, demo id, pair id, object, part, instruction text.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from dme.data.types import Trajectory

LIBRARY_NPZ = "library.npz"
LIBRARY_JSON = "library.json"


@dataclass(frozen=True)
class LibraryEntry:
    """Where one library trajectory came from."""

    id: int
    demo_id: str
    pair_id: int
    object_id: str
    part_name: str | None
    instruction: str | None

    def to_json(self) -> dict[str, Any]:
        return {
            "id": self.id,
            "demo_id": self.demo_id,
            "pair_id": self.pair_id,
            "object_id": self.object_id,
            "part_name": self.part_name,
            "instruction": self.instruction,
        }


@dataclass(eq=False)
class Library:
    """n trajectories: ids, 150-d vectors, embeddings, raw waypoints and source records (row i ↔ ``ids[i]``)."""

    ids: np.ndarray
    vectors: np.ndarray
    embeddings: np.ndarray
    raw_offsets: np.ndarray
    raw_gripper: np.ndarray
    raw_positions: np.ndarray
    raw_orientations: np.ndarray
    entries: list[LibraryEntry]

    def __post_init__(self) -> None:
        n = len(self.entries)
        if self.ids.shape != (n,) or self.vectors.shape[0] != n or self.embeddings.shape[0] != n:
            raise ValueError(
                f"library: inconsistent sizes (ids {self.ids.shape}, vectors {self.vectors.shape}, "
                f"embeddings {self.embeddings.shape}, entries {n})"
            )
        if self.raw_offsets.shape != (n + 1,):
            raise ValueError(f"library: raw_offsets has shape {self.raw_offsets.shape}, expected ({n + 1},)")

    @classmethod
    def from_trajectories(
        cls,
        trajectories: Sequence[Trajectory],
        vectors: np.ndarray,
        embeddings: np.ndarray,
        entries: list[LibraryEntry],
    ) -> Library:
        lengths = np.array([len(t) for t in trajectories], np.int64)
        offsets = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)
        if trajectories:
            grip = np.concatenate([t.gripper for t in trajectories]).astype(np.int8)
            pos = np.concatenate([t.positions for t in trajectories]).astype(np.float64)
            quat = np.concatenate([t.orientations for t in trajectories]).astype(np.float64)
        else:
            grip, pos, quat = np.zeros(0, np.int8), np.zeros((0, 3)), np.zeros((0, 4))
        return cls(
            ids=np.array([e.id for e in entries], np.int64),
            vectors=np.ascontiguousarray(vectors, np.float32),
            embeddings=np.ascontiguousarray(embeddings, np.float32),
            raw_offsets=offsets,
            raw_gripper=grip,
            raw_positions=pos,
            raw_orientations=quat,
            entries=entries,
        )

    def __len__(self) -> int:
        return len(self.entries)

    @cached_property
    def row_of(self) -> dict[int, int]:
        """FAISS id → row."""
        return {int(i): r for r, i in enumerate(self.ids)}

    def raw_trajectory(self, row: int) -> Trajectory:
        a, b = int(self.raw_offsets[row]), int(self.raw_offsets[row + 1])
        return Trajectory(self.raw_gripper[a:b], self.raw_positions[a:b], self.raw_orientations[a:b])

    def normalized_trajectory(self, row: int) -> Trajectory:
        """The 15-waypoint trajectory the embedding was computed from (decoded from the 150-d vector)."""
        from dme.trajectory import decode

        return decode(self.vectors[row])

    # ---- persistence ----------------------------------------------------------------------------------
    def save(self, directory: Path) -> list[Path]:
        """Write ``library.npz`` and ``library.json`` into ``directory``; returns the paths written."""
        npz = directory / LIBRARY_NPZ
        with open(npz, "wb") as f:
            np.savez(
                f,
                ids=self.ids,
                vectors=self.vectors,
                embeddings=self.embeddings,
                raw_offsets=self.raw_offsets,
                raw_gripper=self.raw_gripper,
                raw_positions=self.raw_positions,
                raw_orientations=self.raw_orientations,
            )
        js = directory / LIBRARY_JSON
        js.write_text(json.dumps({"entries": [e.to_json() for e in self.entries]}))
        return [npz, js]

    @classmethod
    def load(cls, directory: Path) -> Library:
        with np.load(directory / LIBRARY_NPZ, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
        records = json.loads((directory / LIBRARY_JSON).read_text())["entries"]
        entries = [LibraryEntry(**r) for r in records]
        return cls(entries=entries, **arrays)
