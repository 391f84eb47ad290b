"""dme build-index --ranking-language: the artifact's segment database uses the sentence encoder and stores the
training instructions' embeddings with the encoder id; the default stays tf-idf.

pytest tests/index_builder/test_build_ranking_language.py
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pytest

from dme.language import tokenize
from dme.language_encoder import DIM, ENCODER_ID, embed_tokens
from index_builder.artifact import load_artifact
from index_builder.builder import BuildConfig, build_artifact
from index_builder.cli import configure
from index_builder.testing import LinearModel, load_linear_model, tiny_dataset


@pytest.mark.parametrize("language", ["bow", "minilm"])
def test_artifact_segments_use_the_ranking_language(language: str, tmp_path: Path) -> None:
    ckpt = LinearModel(seed=3).save(tmp_path / "ckpt")
    ds = tiny_dataset()
    manifest = build_artifact(
        BuildConfig(str(ckpt), ranking_language=language), tmp_path / "art", load_linear_model, dataset=ds
    )
    assert manifest["config"]["ranking_language"] == language
    db = load_artifact(tmp_path / "art", load_linear_model).segments
    assert db is not None and db.config.language == language
    if language == "bow":
        assert db.instruction_embeddings is None
        return
    tokens = [p.instruction.tokens for p in ds.pairs if p.part is not None]
    assert db.instruction_embeddings.shape == (len(tokens), DIM)
    np.testing.assert_allclose(db.instruction_embeddings, embed_tokens(tokens), atol=1e-6)
    with np.load(tmp_path / "art" / "segments.npz", allow_pickle=False) as z:
        assert ENCODER_ID in str(z["meta"])
    q = tokenize(ds.pairs[0].instruction.text)
    assert int(np.argmax(db.language_similarities(q))) in [
        i for i, t in enumerate(tokens) if list(t) == list(ds.pairs[0].instruction.tokens)
    ]


def test_cli_option() -> None:
    parser = configure(argparse.ArgumentParser())
    base = ["--checkpoint", "c", "--out", "o"]
    assert parser.parse_args(base).ranking_language == "bow"
    assert parser.parse_args([*base, "--ranking-language", "minilm"]).ranking_language == "minilm"
    with pytest.raises(SystemExit):
        parser.parse_args([*base, "--ranking-language", "glove"])
