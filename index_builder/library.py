"""The trajectory library an index searches: crowd demonstrations with their sources, stored without pickle.

Files written by :meth:`Library.save` (both read back bit-identically by :meth:`Library.load`):

* ``library.npz`` — ``ids`` (n,) int64 (the FAISS ids), ``vectors`` (n,150) float32 (the 15-waypoint encoding),
  ``embeddings`` (n,25) float32, and the raw waypoints concatenated: ``raw_offsets`` (n+1,) int64,
  ``raw_gripper`` int8, ``raw_positions`` (·,3) float64, ``raw_orientations`` (·,4) float64 (xyzw);
* ``library.json`` — one record per trajectory: id, demo id, pair id, object, part, instruction text.

Optional (part-points format :data:`PART_POINTS_VERSION`, for pose refinement, :mod:`dme.geometry.registration`):
each library trajectory's part point cloud in its part frame, voxel-down-sampled at build time
(:func:`downsample_part`), one copy per distinct part: ``part_offsets`` (P+1,) int64, ``part_points`` (·,3) float32
and ``part_of_row`` (n,) int32 (−1: no part points); ``library.json`` records ``part_points``: version and voxel.
A library written without them loads with ``part_points`` None (no refinement possible).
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
PART_POINTS_VERSION = 1
PART_VOXEL = 0.005  # m: the down-sampling of the stored part clouds


def downsample_part(points: np.ndarray, voxel: float = PART_VOXEL) -> np.ndarray:
    """A part cloud as stored in the library: Open3D voxel down-sampling (voxel centroids), float32."""
    import open3d as o3d

    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, np.float64)))
    return np.asarray(pc.voxel_down_sample(voxel).points, np.float32)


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
    # optional part clouds (see the module docstring): all three or none
    part_offsets: np.ndarray | None = None
    part_points: np.ndarray | None = None
    part_of_row: np.ndarray | None = None
    part_voxel: float = PART_VOXEL

    def __post_init__(self) -> None:
        n = len(self.entries)
        parts = (self.part_offsets, self.part_points, self.part_of_row)
        if any(a is not None for a in parts):
            if any(a is None for a in parts):
                raise ValueError("library: part_offsets, part_points and part_of_row go together")
            off, pts, of_row = parts
            assert off is not None and pts is not None and of_row is not None
            if of_row.shape != (n,) or pts.ndim != 2 or pts.shape[1] != 3 or off.ndim != 1 or off[-1] != len(pts):
                raise ValueError(
                    f"library: inconsistent part points (part_of_row {of_row.shape}, part_points {pts.shape}, "
                    f"part_offsets ending at {off[-1] if off.size else None})"
                )
            if of_row.size and (of_row.min() < -1 or of_row.max() >= len(off) - 1):
                raise ValueError("library: part_of_row refers to an unknown part")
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
        part_clouds: Sequence[np.ndarray] | None = None,
        part_of_row: Sequence[int] | None = None,
    ) -> Library:
        """``part_clouds`` (distinct parts, already down-sampled) and ``part_of_row`` (each row's index into them,
        −1 for none): the optional part points."""
        parts: dict[str, Any] = {}
        if part_clouds is not None and part_of_row is not None:
            clouds = [np.asarray(c, np.float32).reshape(-1, 3) for c in part_clouds]
            sizes = np.array([len(c) for c in clouds], np.int64)
            parts = {
                "part_offsets": np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64),
                "part_points": np.concatenate(clouds) if clouds else np.zeros((0, 3), np.float32),
                "part_of_row": np.asarray(part_of_row, np.int32),
            }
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
            **parts,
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

    def part_cloud(self, row: int) -> np.ndarray | None:
        """The (down-sampled) part point cloud of row ``row`` in its part frame, or None when not stored."""
        if self.part_of_row is None or self.part_offsets is None or self.part_points is None:
            return None
        k = int(self.part_of_row[row])
        if k < 0:
            return None
        return self.part_points[int(self.part_offsets[k]) : int(self.part_offsets[k + 1])]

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
                **(
                    {}
                    if self.part_points is None
                    else {
                        "part_offsets": self.part_offsets,
                        "part_points": self.part_points,
                        "part_of_row": self.part_of_row,
                    }
                ),
            )
        js = directory / LIBRARY_JSON
        doc: dict[str, Any] = {"entries": [e.to_json() for e in self.entries]}
        if self.part_points is not None:
            doc["part_points"] = {"version": PART_POINTS_VERSION, "voxel": self.part_voxel}
        js.write_text(json.dumps(doc))
        return [npz, js]

    @classmethod
    def load(cls, directory: Path) -> Library:
        with np.load(directory / LIBRARY_NPZ, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
        doc = json.loads((directory / LIBRARY_JSON).read_text())
        entries = [LibraryEntry(**r) for r in doc["entries"]]
        meta = doc.get("part_points")
        if meta is not None:
            if meta.get("version") != PART_POINTS_VERSION:
                raise ValueError(
                    f"{directory / LIBRARY_JSON}: part points format {meta.get('version')!r}, this code reads "
                    f"{PART_POINTS_VERSION}; rebuild the artifact"
                )
            arrays["part_voxel"] = float(meta["voxel"])
        return cls(entries=entries, **arrays)
