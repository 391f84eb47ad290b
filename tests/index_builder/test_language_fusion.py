"""Language fusion of an artifact's retrieval (index_builder.language_fusion) against dme.evaluation.fusion.

pytest tests/index_builder/test_language_fusion.py
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from dme.evaluation.fusion import fuse
from index_builder.artifact import Artifact, load_artifact
from index_builder.language_fusion import fuse_retrieved, library_language, query_language
from index_builder.scene_path import retrieve_numpy
from index_builder.testing import build_tiny_artifact, load_linear_model

PTS = np.random.default_rng(0).normal(scale=0.03, size=(300, 3)).astype(np.float32)


@pytest.fixture(scope="module")
def artifact(tmp_path_factory: pytest.TempPathFactory) -> Artifact:
    out = tmp_path_factory.mktemp("fusion") / "a"
    build_tiny_artifact(out, seed=0)
    return load_artifact(out, load_linear_model)


def full_retrieval(artifact: Artifact) -> tuple[np.ndarray, np.ndarray]:
    scores, ids = retrieve_numpy(artifact, PTS, "turn the knob", len(artifact.library))
    return scores, ids


def test_weight_zero_is_the_plain_retrieval(artifact: Artifact) -> None:
    scores, ids = full_retrieval(artifact)
    s, i = fuse_retrieved(artifact, scores, ids, "turn the knob", 0.0, "bow")
    np.testing.assert_array_equal(s, scores)
    np.testing.assert_array_equal(i, ids)


def test_fused_scores_follow_the_formula_and_come_sorted(artifact: Artifact) -> None:
    scores, ids = full_retrieval(artifact)
    s, i = fuse_retrieved(artifact, scores, ids, "turn the knob", 2.0, "bow")
    rows = [artifact.library.row_of[int(j)] for j in ids]
    texts = [artifact.library.entries[r].instruction for r in rows]
    lang = np.array([1.0 if t == "turn the knob" else 0.0 for t in texts])  # cosines over the library's words
    lang += np.array([1.0 / 3.0 if t != "turn the knob" and "the" in t.split() else 0.0 for t in texts])
    want = fuse(scores[None].astype(np.float64), lang[None], 2.0)[0]
    order = np.argsort(-want, kind="stable")
    np.testing.assert_allclose(s, want[order], atol=1e-9)
    np.testing.assert_array_equal(i, ids[order])
    assert np.all(np.diff(s) <= 1e-12)


def test_a_large_weight_returns_the_instructions_own_demos_first(artifact: Artifact) -> None:
    scores, ids = full_retrieval(artifact)
    n_same = sum(e.instruction == "turn the knob" for e in artifact.library.entries)
    plain = [artifact.library.entries[artifact.library.row_of[int(j)]].instruction for j in ids[:n_same]]
    assert plain.count("turn the knob") < n_same  # the stand-in embedding alone mixes them
    _, i = fuse_retrieved(artifact, scores, ids, "turn the knob", 16.0, "bow")
    fused = [artifact.library.entries[artifact.library.row_of[int(j)]].instruction for j in i[:n_same]]
    assert fused == ["turn the knob"] * n_same


def test_retrieve_numpy_with_fusion_is_the_top_of_the_fused_library(artifact: Artifact) -> None:
    scores, ids = full_retrieval(artifact)
    s, i = fuse_retrieved(artifact, scores, ids, "turn the knob", 1.0, "bow")
    s3, i3 = retrieve_numpy(artifact, PTS, "turn the knob", 3, lang_fusion=1.0, fusion_language="bow")
    np.testing.assert_array_equal(i3, i[:3])
    np.testing.assert_allclose(s3, s[:3])


def test_an_entry_without_instruction_has_no_language_evidence(tmp_path: Path) -> None:
    build_tiny_artifact(tmp_path / "a", seed=0)
    art = load_artifact(tmp_path / "a", load_linear_model)
    art.library.entries[0] = dataclasses.replace(art.library.entries[0], instruction=None)
    rows = library_language(art, "bow")
    assert not rows[0].any() and np.all(np.linalg.norm(rows[1:], axis=1) == pytest.approx(1.0))
    np.testing.assert_array_equal(query_language(art, "open drawer", "bow") @ rows.T, 0.0)  # no library word


def test_unknown_language_is_refused(artifact: Artifact) -> None:
    scores, ids = full_retrieval(artifact)
    with pytest.raises(ValueError, match="fusion language"):
        fuse_retrieved(artifact, scores, ids, "turn the knob", 1.0, "words")


def test_a_large_library_is_fused_over_the_indexs_top_pool(artifact: Artifact, monkeypatch: pytest.MonkeyPatch) -> None:
    import index_builder.language_fusion as lf

    monkeypatch.setattr(lf, "FUSION_POOL", 5)
    assert lf.fusion_k(artifact) == 5 < len(artifact.library)
    scores, ids = full_retrieval(artifact)
    s, i = retrieve_numpy(artifact, PTS, "turn the knob", 3, lang_fusion=16.0, fusion_language="bow")
    want_s, want_i = fuse_retrieved(artifact, scores[:5], ids[:5], "turn the knob", 16.0, "bow")
    np.testing.assert_array_equal(i, want_i[:3])  # standardised over the top 5 only
    np.testing.assert_allclose(s, want_s[:3])
    assert set(i.tolist()) <= set(ids[:5].tolist())
