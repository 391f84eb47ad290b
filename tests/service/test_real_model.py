"""End to end with the real DME model: tiny synthetic data → a few seconds of training → dme build-index →
uvicorn → dme-client, for a part and for a scene. Answers are checked against LoadedModel + brute force.

    pytest tests/service/test_real_model.py
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from dme_client import DMEClient

from dme.data import load_dataset
from dme.language import tokenize
from index_builder.artifact import load_artifact
from index_builder.cli import build_index_main
from index_builder.inputs import part_inputs
from service.testing import serve_in_subprocess

OPTIONS = {"n_objects": 6, "points_per_scene": 8000}


@pytest.fixture(scope="module")
def real_artifact(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from dme.model.checkpoint import save_checkpoint
    from dme.model.config import RunConfig
    from dme.model.method import fit_split, split_for_training

    root = tmp_path_factory.mktemp("real")
    ds = load_dataset("synthetic", **OPTIONS)
    config = RunConfig(dataset="synthetic", dataset_options=OPTIONS, fold="all").override(
        **{"train.max_epochs": 1, "train.embed_pretrain_epochs": 1, "train.pc_features": "coarse",
           "train.progress": False}
    )  # fmt: skip
    trained = fit_split(split_for_training(ds, "all", seed=0), config)
    ckpt = save_checkpoint(root / "ckpt", trained, dataset=ds, fold="all")
    argv = ["--checkpoint", str(ckpt), "--dataset", "synthetic", "--out", str(root / "artifact")]
    for k, v in OPTIONS.items():
        argv += ["--dataset-option", f"{k}={json.dumps(v)}"]
    assert build_index_main(argv) == 0
    return root / "artifact"


@pytest.fixture(scope="module")
def real_server(real_artifact: Path) -> Iterator[str]:
    with serve_in_subprocess(real_artifact, {}, ready_timeout_s=120) as url:
        yield url


@pytest.mark.slow  # ~30 s on 2 busy cores; the fast variants use the stand-in model
def test_part_and_scene_with_the_real_model(real_artifact: Path, real_server: str) -> None:
    ds = load_dataset("synthetic", **OPTIONS)
    art = load_artifact(real_artifact)
    assert art.segments is not None and len(art.library) == sum(not d.expert for d in ds.demos)
    pair = ds.pairs[0]
    assert pair.part is not None
    pc, bow = part_inputs(art.model, pair.part.points, pair.instruction.tokens)
    q = art.model.embed_pairs(pc[None], bow[None])[0]
    s = art.library.embeddings @ q
    expect = art.library.ids[np.argsort(-s, kind="stable")[:3]]
    with DMEClient(real_server, timeout=120) as c:
        r = c.infer_part(pair.part.points, pair.instruction.text or " ".join(pair.instruction.tokens), k=3)
        assert [t.id for t in r.trajectories] == expect.tolist()
        assert r.artifact_version == art.version
        scene = ds.scenes[pair.object_id]
        sr = c.infer(scene.points, pair.instruction.text or "pull", k=1, sensor_origin=scene.sensor_origin.tolist())
    step = sr.steps[0]
    assert len(step.segment.point_indices) > 0
    assert step.segment.point_indices.max() < len(scene.points)
    assert len(step.trajectories) == 1 and np.isfinite(step.best.score)
    assert tokenize(step.instruction)


@pytest.mark.slow
def test_part_inputs_inline_and_on_the_worker_thread_agree(real_artifact: Path, real_server: str) -> None:
    """``DME_INLINE_PART_POINTS=0`` (every part's grids on the worker thread) answers exactly as the default
    (small parts on the event loop), and a part above the threshold takes the thread path of the same server."""
    ds = load_dataset("synthetic", **OPTIONS)
    pair = ds.pairs[0]
    assert pair.part is not None and len(pair.part.points) <= 4096
    text = pair.instruction.text or " ".join(pair.instruction.tokens)
    big = np.repeat(pair.part.points, 4096 // len(pair.part.points) + 1, axis=0)  # same cells, > 4096 points
    with DMEClient(real_server, timeout=120) as c:
        inline = c.infer_part(pair.part.points, text, k=3)
        big_default = c.infer_part(big, text, k=3)
    env = {"DME_INLINE_PART_POINTS": "0"}
    with serve_in_subprocess(real_artifact, env, ready_timeout_s=120) as url, DMEClient(url, timeout=120) as c:
        threaded = c.infer_part(pair.part.points, text, k=3)
    assert [t.id for t in inline.trajectories] == [t.id for t in threaded.trajectories]
    assert [t.score for t in inline.trajectories] == [t.score for t in threaded.trajectories]
    # every cell's count times the same factor: the normalised grid, hence the answer, is the same up to rounding
    assert [t.id for t in big_default.trajectories] == [t.id for t in inline.trajectories]
    np.testing.assert_allclose(
        [t.score for t in big_default.trajectories], [t.score for t in inline.trajectories], rtol=1e-4, atol=1e-5
    )
