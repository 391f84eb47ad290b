"""``dme build-index`` stores the library's DTW-MT matrix (``dtw_mt.npy``) for decode=mbr, up to
``BuildConfig.dtw_matrix_max`` trajectories, and the loader checks its shape.

    pytest tests/index_builder/test_builder_dtw.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from dme.dtw_mt import dtw_mt
from index_builder.artifact import DTW_FILE, ArtifactError, load_artifact, write_manifest
from index_builder.builder import BuildConfig, build_artifact
from index_builder.testing import LinearModel, build_tiny_artifact, load_linear_model, tiny_dataset


def test_the_artifact_holds_the_library_dtw_matrix(tmp_path: Path) -> None:
    manifest = build_tiny_artifact(tmp_path / "a", seed=0)
    assert manifest["dtw_matrix"] is True and DTW_FILE in manifest["files"]
    art = load_artifact(tmp_path / "a", load_linear_model)
    n = len(art.library)
    assert art.dtw is not None and art.dtw.shape == (n, n) and art.dtw.dtype == np.float32
    np.testing.assert_array_equal(art.dtw, art.dtw.T)
    assert np.all(np.diag(art.dtw) == 0)
    ds = tiny_dataset(seed=0)
    by_demo = {d.demo_id: d.trajectory for d in ds.demos}
    for i, j in [(0, 1), (3, 17), (5, n - 1)]:  # library rows → their demonstrations
        a, b = (by_demo[art.library.entries[r].demo_id] for r in (i, j))
        assert art.dtw[i, j] == pytest.approx(dtw_mt(a, b), rel=1e-6)


def test_no_matrix_above_the_limit_and_a_wrong_shape_is_refused(tmp_path: Path) -> None:
    ckpt = LinearModel(3).save(tmp_path / "ckpt")
    cfg = BuildConfig(str(ckpt), segments=False, dtw_matrix_max=10)  # the tiny library has 24
    manifest = build_artifact(cfg, tmp_path / "b", load_linear_model, dataset=tiny_dataset(seed=0))
    assert manifest["dtw_matrix"] is False and DTW_FILE not in manifest["files"]
    assert load_artifact(tmp_path / "b", load_linear_model).dtw is None
    np.save(tmp_path / "b" / DTW_FILE, np.zeros((3, 3), np.float32), allow_pickle=False)
    info = {k: v for k, v in manifest.items() if k not in ("files", "artifact_version", "format_version")}
    write_manifest(tmp_path / "b", info)  # a consistent manifest over the wrong file
    with pytest.raises(ArtifactError, match="shape"):
        load_artifact(tmp_path / "b", load_linear_model)
