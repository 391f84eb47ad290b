"""Multiple segmentations in training (``train.multiple_segmentations``) on a tiny synthetic dataset: the extra
pairs are exactly the training objects' second segmentations, their inputs are built like a training pair's, the
SDA point-cloud stage sees every candidate, off holds the training pairs only, and the flag round-trips."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import torch

from dme.data import load_dataset
from dme.data.dataset import Dataset
from dme.evaluation.protocol import FoldSplit, ProtocolConfig, make_splits
from dme.features import training_vocabulary
from dme.model import pretrain as pretrain_module
from dme.model.config import RunConfig, TrainConfig, config_for_method
from dme.model.data import FoldData, build_fold_data, multiple_segmentations_on, pair_inputs_for
from dme.model.inputs import (
    Normalization,
    bag_of_words,
    demo_encodings,
    raw_pc_feature,
    raw_pc_features,
    resolve_pc_features,
)
from dme.model.method import make_method
from dme.segmentation.multiple import (
    EXTRA_SUFFIX,
    cached_multiple_segmentations,
    candidate_input,
    multiple_segmentations,
    restrict,
)
from dme.segmentation.scenes import part_index

FAST = {"eval_every": 0, "max_epochs": 2, "sda_epochs": 2, "embed_pretrain_epochs": 1, "batch_size": 16}


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    d = tmp_path_factory.mktemp("dme-cache")
    mp = pytest.MonkeyPatch()
    mp.setenv("DME_CACHE_DIR", str(d))
    yield d
    mp.undo()


@pytest.fixture(scope="module")
def ds(cache_dir: Path) -> Dataset:
    return load_dataset("synthetic", n_objects=6, points_per_scene=8000)


@pytest.fixture(scope="module")
def split(ds: Dataset) -> FoldSplit:
    return make_splits(ds, ProtocolConfig(seed=0, folds=(1,)))[0]


def _train(**over: object) -> TrainConfig:
    return RunConfig().override(**{"train.progress": False, **{f"train.{k}": v for k, v in over.items()}}).train


@pytest.fixture(scope="module")
def on(split: FoldSplit) -> FoldData:
    return build_fold_data(split, _train(multiple_segmentations=True))


@pytest.fixture(scope="module")
def off(split: FoldSplit) -> FoldData:
    return build_fold_data(split, _train(multiple_segmentations=False))


def test_auto_is_on_for_labelled_scenes_only(ds: Dataset, tiny_split: FoldSplit) -> None:
    assert multiple_segmentations_on(ds, _train())
    assert not multiple_segmentations_on(tiny_split.dataset, _train())  # grids only, like the real pack
    with pytest.raises(ValueError, match="no labelled scenes"):
        multiple_segmentations_on(tiny_split.dataset, _train(multiple_segmentations=True))
    assert config_for_method("dme").train.multiple_segmentations == "auto"
    assert config_for_method("dme-no-multiseg").train.multiple_segmentations is False
    assert config_for_method("sung2015").train.multiple_segmentations is False
    for name in ("dme-no-pretrain", "dme-sda", "dme-lmnn"):  # each ablation differs from dme in one thing only
        assert config_for_method(name).train.multiple_segmentations == "auto"


def test_on_adds_exactly_the_training_objects_second_segmentations(
    ds: Dataset, split: FoldSplit, on: FoldData, off: FoldData
) -> None:
    n = len(off.train_pairs)
    assert on.train_pairs[:n] == off.train_pairs and on.train_pairs[n:] == on.extra_pairs
    # an independent computation over the training objects only
    ref = multiple_segmentations(ds, split.train_objects, progress=False)
    want = {ref.origin[p.pair_id] for p in ref.extra_pairs if ds.crowd_demos_of.get(ref.origin[p.pair_id])}
    assert want and set(on.extra_origin.values()) == want and len(on.extra_pairs) == len(want)
    held_out = split.val_objects | split.test_objects
    assert all(ds.pair_by_id[o].object_id in split.train_objects for o in on.extra_origin.values())
    everything = cached_multiple_segmentations(ds, progress=False)
    assert any(p.object_id in held_out for p in everything.extra_pairs)  # there were some to leak
    # their re-expressed crowd demos are appended to the training pool, nothing else
    n_extra_demos = sum(len(ds.crowd_demos_of[o]) for o in on.extra_origin.values())
    assert len(on.pool) == len(off.pool) + n_extra_demos
    np.testing.assert_array_equal(on.pool[: len(off.pool)], off.pool)
    assert np.all(on.pool[len(off.pool) :] >= len(ds.demos))
    torch.testing.assert_close(on.delta[: len(off.pool), : len(off.pool)], off.delta, rtol=0, atol=0)
    # each extra pair's anchor τ* is one of its own re-expressed demos
    for i, pid in enumerate(on.extra_pairs):
        m = int(on.medoid[n + i])
        assert m >= len(off.pool)
        k = int(on.pool[m]) - len(ds.demos)
        assert everything.extra_demos[k].pair_id == pid
        assert float(on.delta[m, m]) == 0.0 and bool(on.relevant[n + i, m])
    # validation: the split's own pool, the same targets
    torch.testing.assert_close(on.val_traj.shape, off.val_traj.shape)
    torch.testing.assert_close(on.val_delta, off.val_delta, rtol=0, atol=0)
    assert on.val_pairs == off.val_pairs and not set(on.val_pairs) & set(on.train_pairs)


def test_extra_pair_inputs_are_built_like_training_pairs(ds: Dataset, split: FoldSplit, on: FoldData) -> None:
    # parity: the true part's rows and frame through the candidate path give the training pair's own input
    for pid in split.train_pairs[:3]:
        p = ds.pair_by_id[pid]
        scene = ds.scenes[p.object_id]
        rows = np.flatnonzero(scene.labels == part_index(scene, p))
        assert p.part is not None
        want = raw_pc_feature(ds, p, "compact", True)
        np.testing.assert_array_equal(candidate_input(p.part.points, p.part.frame, scene, rows), want)
    # and each extra pair's row: its candidate's points with the rest of the scene and the sensor as context
    ms = cached_multiple_segmentations(ds, progress=False)
    by_id = {p.pair_id: p for p in ms.extra_pairs}
    n = len(on.train_pairs) - len(on.extra_pairs)
    for i, pid in enumerate(on.extra_pairs):
        ep = by_id[pid]
        assert ep.part is not None and ep.part.name.endswith(EXTRA_SUFFIX)
        raw = candidate_input(ep.part.points, ep.part.frame, ds.scenes[ep.object_id], ms.extra_indices[pid])
        np.testing.assert_array_equal(on.pc[n + i].numpy(), on.norm.pc(raw[None])[0])
        assert not np.array_equal(raw, candidate_input(ep.part.points, ep.part.frame, None, None))
        orig = ds.pair_by_id[on.extra_origin[pid]]
        torch.testing.assert_close(on.bow[n + i], on.bow[on.train_pairs.index(orig.pair_id)], rtol=0, atol=0)


def test_pretraining_sees_the_training_scenes_candidates(
    ds: Dataset, split: FoldSplit, on: FoldData, off: FoldData, monkeypatch: pytest.MonkeyPatch
) -> None:
    ms = restrict(cached_multiple_segmentations(ds, progress=False), split.train_objects)
    assert set(ms.candidate_objects) <= split.train_objects and on.n_candidates == len(ms.candidate_points) > 0
    n = len(on.train_pairs)
    assert on.pc_pretrain.shape == (n + on.n_candidates, 2000)
    torch.testing.assert_close(on.pc_pretrain[:n], on.pc, rtol=0, atol=0)
    np.testing.assert_array_equal(on.pc_pretrain[n:].numpy(), on.norm.pc(ms.pretraining_grids(ds)))
    assert off.pc_pretrain is off.pc and off.n_candidates == 0
    seen: dict[str, int] = {}
    real = pretrain_module.train_autoencoder

    def spy(encoder, params, inputs, hidden_dim, cfg, gen, desc):  # type: ignore[no-untyped-def]
        seen[desc] = len(inputs)
        return real(encoder, params, inputs, hidden_dim, cfg, gen, desc)

    monkeypatch.setattr(pretrain_module, "train_autoencoder", spy)
    for name, want_h2 in (("dme", None), ("dme-sda", n)):
        seen.clear()
        make_method(name, **FAST, progress=False, multiple_segmentations=True).fit(split)
        assert seen["SDA pc"] == n + on.n_candidates and seen["SDA traj"] == len(on.pool)
        if want_h2 is not None:
            assert seen["SDA h2,pl"] == want_h2  # pairs (with an instruction), the extra ones included


def _check_training_pairs_only(split: FoldSplit, cfg: TrainConfig, fd: FoldData) -> None:
    """``fd`` holds the split's training pairs and pool and nothing more, each field as the paper's training set
    defines it (checked against the input helpers, field by field)."""
    ds = split.dataset
    pool = np.asarray(split.pool, np.int64)
    in_pool = set(pool.tolist())
    pairs = [p for p in split.train_pairs if any(int(r) in in_pool for r in split.demos_of(p))]
    assert fd.train_pairs == pairs and fd.extra_pairs == [] and fd.extra_origin == {} and fd.n_candidates == 0
    assert fd.vocab.words == training_vocabulary(ds, pairs).words
    np.testing.assert_array_equal(fd.pool, pool)
    mode = resolve_pc_features(ds, cfg.pc_features)
    pc_raw = raw_pc_features(ds, pairs, mode, cfg.use_scene)
    traj_raw = demo_encodings(ds)[pool]
    norm = Normalization.fit(mode, pc_raw, traj_raw, cfg.traj_standardize, cfg.pc_norm)
    np.testing.assert_array_equal(fd.pc.numpy(), norm.pc(pc_raw))
    np.testing.assert_array_equal(fd.traj.numpy(), norm.traj(traj_raw))
    assert fd.pc_pretrain is fd.pc
    bow = bag_of_words(fd.vocab, [ds.pair_by_id[p].instruction.tokens for p in pairs])
    np.testing.assert_array_equal(fd.bow.numpy(), bow)
    delta = np.asarray(split.dtw[np.ix_(pool, pool)], np.float32)
    np.testing.assert_array_equal(fd.delta.numpy(), delta)
    index = {int(r): i for i, r in enumerate(pool)}
    medoid = [index[split.medoid([r for r in split.demos_of(p) if int(r) in index])] for p in pairs]
    np.testing.assert_array_equal(fd.medoid.numpy(), medoid)
    d_med = delta[medoid]
    np.testing.assert_array_equal(fd.relevant.numpy(), d_med < cfg.t_s)
    np.testing.assert_array_equal(fd.irrelevant.numpy(), d_med > cfg.t_d)
    np.testing.assert_array_equal(fd.examples.numpy(), np.argwhere(d_med < cfg.t_s))
    val_pc, val_bow = pair_inputs_for(split, list(split.val_pairs), fd.vocab, norm, cfg.use_scene)
    torch.testing.assert_close(fd.val_pc, val_pc, rtol=0, atol=0)
    torch.testing.assert_close(fd.val_bow, val_bow, rtol=0, atol=0)
    val_delta = split.dtw[np.ix_(np.asarray(split.val_targets, np.int64), pool)]
    np.testing.assert_array_equal(fd.val_delta.numpy(), np.asarray(val_delta, np.float32))
    torch.testing.assert_close(fd.val_traj, fd.traj, rtol=0, atol=0)


def test_off_holds_the_training_pairs_only(split: FoldSplit, tiny_split: FoldSplit, off: FoldData) -> None:
    cfg = _train(multiple_segmentations=False)
    _check_training_pairs_only(split, cfg, off)
    _check_training_pairs_only(tiny_split, _train(), build_fold_data(tiny_split, _train()))  # tiny: "auto" is off


def test_segmentation_cache_is_npz_and_reloads(ds: Dataset, cache_dir: Path) -> None:
    first = cached_multiple_segmentations(ds, progress=False)
    files = list((cache_dir / "multiseg").glob("segments-*.npz"))
    assert len(files) == 1
    with np.load(files[0], allow_pickle=False) as z:
        assert {"objects", "indices", "frames", "iou"} <= set(z.files)
    again = cached_multiple_segmentations(ds, progress=False, use_cache=True)
    assert again is first  # memoised in the process
    from dme.segmentation import multiple

    monkeypatch = pytest.MonkeyPatch()
    monkeypatch.setattr(multiple, "_MEMO", {})
    monkeypatch.setattr(multiple, "segment_scenes", lambda *a, **k: pytest.fail("the npz cache was not used"))
    reloaded = cached_multiple_segmentations(ds, progress=False)
    monkeypatch.undo()
    assert reloaded.origin == first.origin and len(reloaded.candidate_points) == len(first.candidate_points)
    for a, b in zip(reloaded.extra_pairs, first.extra_pairs, strict=True):
        assert a.part is not None and b.part is not None
        np.testing.assert_array_equal(a.part.points, b.part.points)
        np.testing.assert_array_equal(a.part.frame, b.part.frame)
    for a, b in zip(reloaded.extra_demos, first.extra_demos, strict=True):
        np.testing.assert_array_equal(a.trajectory.positions, b.trajectory.positions)


def test_flag_round_trips_through_the_checkpoint(split: FoldSplit, tmp_path: Path) -> None:
    from dme.model.checkpoint import load_checkpoint, save_checkpoint

    for value in (True, False, "auto"):
        c = RunConfig().override(**{"train.multiple_segmentations": value})
        assert RunConfig.from_json(c.to_json()).train.multiple_segmentations == value
    m = make_method("dme-no-multiseg", **FAST, progress=False)
    m.fit(split)
    assert m.trained is not None
    save_checkpoint(tmp_path / "ck", m.trained, dataset=split.dataset, fold=1)
    loaded = load_checkpoint(tmp_path / "ck")
    assert loaded.config.train.multiple_segmentations is False and loaded.config.method == "dme-no-multiseg"
