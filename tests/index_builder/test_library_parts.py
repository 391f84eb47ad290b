"""The library's part points (pose refinement): stored down-sampled at build time, read back bit-identically, and
absent (None) in a library written without them."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from index_builder.builder import BuildConfig, build_artifact
from index_builder.library import LIBRARY_JSON, LIBRARY_NPZ, PART_VOXEL, Library, downsample_part
from index_builder.testing import LinearModel, load_linear_model, tiny_dataset


@pytest.fixture()
def art(tmp_path: Path) -> Path:
    ckpt = LinearModel(seed=3).save(tmp_path / "ckpt")
    build_artifact(BuildConfig(str(ckpt), segments=False), tmp_path / "art", load_linear_model, dataset=tiny_dataset())
    return tmp_path / "art"


def test_each_row_has_its_pairs_part_down_sampled(art: Path) -> None:
    ds = tiny_dataset()
    lib = Library.load(art)
    assert lib.part_of_row is not None and lib.part_voxel == PART_VOXEL
    for row, e in enumerate(lib.entries):
        cloud = lib.part_cloud(row)
        assert cloud is not None and cloud.dtype == np.float32
        ref = downsample_part(ds.pair_by_id[e.pair_id].part.points)
        np.testing.assert_array_equal(cloud, ref)
        assert len(cloud) <= len(ds.pair_by_id[e.pair_id].part.points)
    # one stored copy per distinct part
    assert len(lib.part_offsets) - 1 == len({(e.object_id, e.part_name) for e in lib.entries})
    assert json.loads((art / LIBRARY_JSON).read_text())["part_points"] == {"version": 1, "voxel": PART_VOXEL}


def test_round_trip_and_a_library_without_part_points(art: Path, tmp_path: Path) -> None:
    lib = Library.load(art)
    copy = tmp_path / "copy"
    copy.mkdir()
    lib.save(copy)
    for name in (LIBRARY_NPZ, LIBRARY_JSON):
        assert (art / name).read_bytes() == (copy / name).read_bytes()
    # an older library (no part arrays, no part_points record) still loads, without part clouds
    with np.load(art / LIBRARY_NPZ, allow_pickle=False) as z:
        old = {k: z[k] for k in z.files if not k.startswith("part_")}
    np.savez(copy / LIBRARY_NPZ, **old)
    doc = json.loads((art / LIBRARY_JSON).read_text())
    (copy / LIBRARY_JSON).write_text(json.dumps({"entries": doc["entries"]}))
    old_lib = Library.load(copy)
    assert old_lib.part_points is None and old_lib.part_cloud(0) is None
    np.testing.assert_array_equal(old_lib.vectors, lib.vectors)


def test_a_newer_part_points_format_is_refused(art: Path) -> None:
    doc = json.loads((art / LIBRARY_JSON).read_text())
    doc["part_points"]["version"] = 99
    (art / LIBRARY_JSON).write_text(json.dumps(doc))
    with pytest.raises(ValueError, match="part points format 99"):
        Library.load(art)


def test_inconsistent_part_arrays_are_refused(art: Path) -> None:
    lib = Library.load(art)
    with pytest.raises(ValueError, match="go together"):
        Library(**{**lib.__dict__, "part_points": None})
    bad = lib.part_of_row.copy()
    bad[0] = len(lib.part_offsets)
    with pytest.raises(ValueError, match="unknown part"):
        Library(**{**lib.__dict__, "part_of_row": bad})
