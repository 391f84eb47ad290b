"""Inference precision of Φ_PL (``LoadedModel.set_precision``): fp32 stays bit-identical, bf16 / int8 change the
scores only slightly and the top-1 pick almost never.

Thresholds. On real checkpoints (docs/benchmarks.md, "Inference speed") bf16 agreed with fp32 on 100 % of the
top-1 picks (246 pack pairs, fold-1 model; 244 synthetic pairs, default model) with max |Δscore| ≈ 0.1–0.2 % of
the largest |score|; int8 on 98.4–99.2 % with max |Δscore| ≈ 1–2 %. The tiny model here is trained for two
epochs only and its pool holds near-duplicate demos (noisy copies of three motions), so exact top-1 ties between
copies are common: the test asks for ≥ 95 % (bf16) / ≥ 90 % (int8) exact top-1 agreement, for the *motion* of the
pick to agree on every query (what the answer is about), and for |Δscore| ≤ 1 % (bf16) / 5 % (int8) of the
largest |score|. A broken mode (wrong layer, unscaled weights, lost bias) fails all three.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from dme.evaluation.protocol import FoldSplit
from dme.model.checkpoint import (
    PRECISIONS,
    LoadedModel,
    bf16_supported,
    int8_supported,
    load_checkpoint,
    save_checkpoint,
)
from dme.model.data import pair_inputs_for
from dme.model.inputs import demo_encodings
from dme.model.method import make_method
from tests.model.conftest import MOTIONS

AGREEMENT = {"bf16": 95.0, "int8": 90.0}  # % exact top-1 agreement with fp32 (see the module docstring)
SCORE_TOLERANCE = {"bf16": 0.01, "int8": 0.05}  # max |Δscore| / max |score|


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory: pytest.TempPathFactory, tiny_split: FoldSplit) -> Path:
    m = make_method("dme", eval_every=0, max_epochs=2, sda_epochs=1, embed_pretrain_epochs=1, progress=False)
    m.fit(tiny_split)
    assert m.trained is not None
    return save_checkpoint(tmp_path_factory.mktemp("prec") / "ckpt", m.trained, dataset=tiny_split.dataset)


@pytest.fixture(scope="module")
def inputs(checkpoint: Path, tiny_split: FoldSplit) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every pair of the tiny set (pc, bow) and every demo as the pool (normalised trajectory inputs)."""
    m = load_checkpoint(checkpoint)
    ds = tiny_split.dataset
    pc, bow = pair_inputs_for(tiny_split, [p.pair_id for p in ds.pairs], m.vocab, m.norm, m.config.train.use_scene)
    traj = m.norm.traj(demo_encodings(ds))
    return pc.numpy(), bow.numpy(), traj


def test_fp32_is_the_trained_network_bit_for_bit(checkpoint: Path, inputs: tuple[np.ndarray, ...]) -> None:
    pc, bow, _traj = inputs
    m = load_checkpoint(checkpoint)
    assert m.precision == "fp32"
    with torch.no_grad():
        ref = m.network.embed_pl(torch.from_numpy(pc), torch.from_numpy(bow)).numpy()
    np.testing.assert_array_equal(m.embed_pairs(pc, bow), ref)
    for p in PRECISIONS:  # a round trip through the other modes leaves fp32 untouched
        if (p == "bf16" and not bf16_supported()) or (p == "int8" and not int8_supported()):
            continue
        m.set_precision(p)
    m.set_precision("fp32")
    np.testing.assert_array_equal(m.embed_pairs(pc, bow), ref)
    np.testing.assert_array_equal(load_checkpoint(checkpoint, precision="fp32").embed_pairs(pc, bow), ref)


@pytest.mark.parametrize("precision", ["bf16", "int8"])
def test_reduced_precision_agrees_with_fp32(
    precision: str, checkpoint: Path, inputs: tuple[np.ndarray, ...], tiny_split: FoldSplit
) -> None:
    pc, bow, traj = inputs
    supported = bf16_supported() if precision == "bf16" else int8_supported()
    if not supported:  # refused clearly, never silently run emulated
        with pytest.raises(ValueError, match=precision):
            load_checkpoint(checkpoint, precision=precision)
        return
    ref = load_checkpoint(checkpoint)
    low = load_checkpoint(checkpoint, precision=precision)
    assert low.precision == precision
    # the trajectory branch (the library) stays float32, bit for bit
    np.testing.assert_array_equal(low.embed_trajectories(traj), ref.embed_trajectories(traj))
    z_t = ref.embed_trajectories(traj)
    s_ref = ref.embed_pairs(pc, bow) @ z_t.T
    z_low = low.embed_pairs(pc, bow)
    assert z_low.dtype == np.float32 and z_low.shape == (len(pc), ref.embedding_dim)
    s_low = z_low @ z_t.T
    assert not np.array_equal(s_low, s_ref)  # it really runs at another precision
    assert np.abs(s_low - s_ref).max() <= SCORE_TOLERANCE[precision] * np.abs(s_ref).max()
    top_ref, top_low = s_ref.argmax(1), s_low.argmax(1)
    assert (top_ref == top_low).mean() * 100.0 >= AGREEMENT[precision]
    ds = tiny_split.dataset
    motion = np.array([MOTIONS.index(ds.pair_by_id[d.pair_id].motion) for d in ds.demos])
    np.testing.assert_array_equal(motion[top_low], motion[top_ref])


def test_unknown_precision_is_refused(checkpoint: Path) -> None:
    with pytest.raises(ValueError, match="fp16"):
        load_checkpoint(checkpoint, precision="fp16")
    m = load_checkpoint(checkpoint)
    with pytest.raises(ValueError, match="expected one of"):
        m.set_precision("float8")
    assert m.precision == "fp32"


def test_loaded_model_built_directly_defaults_to_fp32(checkpoint: Path) -> None:
    m = load_checkpoint(checkpoint)
    direct = LoadedModel(network=m.network, config=m.config, vocab=m.vocab, norm=m.norm, meta={}, path=Path("."))
    assert direct.precision == "fp32"


@pytest.mark.parametrize("precision", ["bf16", "int8"])
def test_every_layer_term_is_kept(precision: str) -> None:
    """A random network of the paper's sizes with large biases: the reduced-precision Φ_PL stays within tolerance
    of fp32 (a dropped bias or a layer left out of the copy would not), Φ_T is the original module."""
    from dme.model.checkpoint import pl_network
    from dme.model.config import ModelConfig
    from dme.model.network import DMENetwork

    if not (bf16_supported() if precision == "bf16" else int8_supported()):
        with pytest.raises(ValueError, match=precision):
            pl_network(DMENetwork(ModelConfig()), precision)
        return
    torch.manual_seed(0)
    net = DMENetwork(ModelConfig()).eval()
    with torch.no_grad():
        for layer in (net.pc1, net.lang1, net.pc2, net.lang2, net.pl3):
            layer.bias.uniform_(0.5, 1.0)
    low = pl_network(net, precision)
    assert low is not net and pl_network(net, "fp32") is net
    rng = np.random.default_rng(0)
    pc = torch.from_numpy(rng.random((64, net.config.pc_dim), dtype=np.float32))
    bow = torch.from_numpy((rng.random((64, net.config.lang_dim)) < 0.05).astype(np.float32))
    with torch.no_grad():
        ref, got = net.embed_pl(pc, bow), low.embed_pl(pc, bow)
    err = (got - ref).abs().max().item() / ref.abs().max().item()
    assert 0.0 < err <= SCORE_TOLERANCE[precision] / 2
