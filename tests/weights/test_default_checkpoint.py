"""The shipped default checkpoint (dme/weights/default) is what its training command makes: the same run config
(the command's defaults, with the language input sized by the checkpoint's vocabulary; the progress bar aside),
the same dataset content hash, and weights that load (safetensors, no pickle) into the network the config says."""

from __future__ import annotations

import argparse
import json

import numpy as np
import pytest

from dme.commands.train import add_parser, config_from_args
from dme.data import load_dataset
from dme.model.checkpoint import FILES, load_checkpoint
from dme.model.config import RunConfig
from dme.utils.simd import simd_family
from dme.weights import DEFAULT_CHECKPOINT, TRAIN_ARGS, default_checkpoint


def command_config() -> RunConfig:
    parser = argparse.ArgumentParser()
    add_parser(parser.add_subparsers())
    return config_from_args(parser.parse_args([*TRAIN_ARGS, "--out", "unused"]))


def test_shipped_files_present() -> None:
    assert default_checkpoint() == DEFAULT_CHECKPOINT
    for name in FILES:
        assert (DEFAULT_CHECKPOINT / name).is_file(), name
    assert (DEFAULT_CHECKPOINT / "model.safetensors").stat().st_size < 10 * 2**20  # a few MB, fit for git


def test_config_is_the_training_commands() -> None:
    shipped = RunConfig.from_json((DEFAULT_CHECKPOINT / "config.json").read_text())
    vocab = json.loads((DEFAULT_CHECKPOINT / "vocab.json").read_text())
    words = vocab["words"] if isinstance(vocab, dict) else vocab
    expected = command_config()
    # training sizes the language input from the vocabulary it builds, and whether a progress bar was drawn does
    # not change the weights; everything else is the command's
    expected = expected.override(**{"model.lang_dim": len(words), "train.progress": shipped.train.progress})
    assert json.loads(shipped.to_json()) == json.loads(expected.to_json())


# The embedded dataset's content hash per family of numpy SIMD kernels (dme/utils/simd.py): the checkpoint was
# trained on an avx512_skx machine (its meta.json records that hash); the same code makes the baseline one on
# AVX2 / SSE machines (the last bits of some coordinates differ, nothing else).
DATA_HASHES = {
    "avx512_skx": "2b56e939549fdef5752987aaed1ea3d7aef83e36b56ac1f3b17bfbad16740ed6",
    "baseline": "237edba14058374cfb9398d7e35111f389df2423962869e4b7d021c2b877fd58",
}


def test_data_hash_is_the_embedded_datasets() -> None:
    meta = json.loads((DEFAULT_CHECKPOINT / "meta.json").read_text())
    config = command_config()
    ds = load_dataset(config.dataset, config.data_path, **config.dataset_options)
    assert meta["dataset"] == config.dataset
    assert meta["fold"] == config.fold
    assert meta["data_content_hash"] == DATA_HASHES["avx512_skx"]  # what it was trained on
    assert ds.content_hash == DATA_HASHES[simd_family()]  # what the command loads on this CPU


def test_weights_load_and_embed() -> None:
    model = load_checkpoint(DEFAULT_CHECKPOINT)
    n_params = sum(p.numel() for p in model.network.parameters())
    assert n_params == json.loads((DEFAULT_CHECKPOINT / "meta.json").read_text())["parameters"]
    traj = model.embed_trajectories(np.zeros((2, model.config.model.traj_dim), np.float32))
    assert np.asarray(traj).shape == (2, model.config.model.embed_dim)
    assert np.isfinite(np.asarray(traj)).all()


@pytest.mark.parametrize("name", ["config.json", "meta.json", "normalization.json", "vocab.json"])
def test_json_files_parse(name: str) -> None:
    json.loads((DEFAULT_CHECKPOINT / name).read_text())
