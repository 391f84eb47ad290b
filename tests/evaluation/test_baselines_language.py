"""The NN baselines under ``model.language``: bow by default (old rows unchanged), the sentence encoder's cosine with
``minilm``, their mean with ``both``; settings reach them through ``dme evaluate --method "lang-nn KEY=VALUE"``.

pytest tests/evaluation/test_baselines_language.py
"""

from __future__ import annotations

import numpy as np
import pytest

from dme.data.dataset import Dataset
from dme.data.types import Demonstration, Instruction, Pair
from dme.evaluation.baselines import NearestNeighbourMethod, make_baseline
from dme.evaluation.methods import method_factory
from dme.evaluation.protocol import ProtocolConfig, make_splits
from dme.evaluation.run import evaluate
from dme.language_encoder import embed_tokens
from tests.evaluation.test_harness import _traj

TRAIN = ("open the drawer", "turn on the faucet")
TEST = ("slide out the tray", "run water from the tap")  # no word in common with TRAIN but "the"


def paraphrase_dataset(n_objects: int = 20) -> tuple[Dataset, np.ndarray]:
    """Motion = object parity; training objects say TRAIN[m], the fold-1 objects say TEST[m] (unseen words);
    grids carry nothing."""
    rng = np.random.default_rng(0)
    folds = {f"obj{i:03d}": i % 5 + 1 for i in range(n_objects)}
    pairs, demos, motion = [], [], []
    for i in range(n_objects):
        m = i % 2
        text = (TEST if folds[f"obj{i:03d}"] == 1 else TRAIN)[m]
        pairs.append(Pair(i, f"obj{i:03d}", Instruction(text), grid=np.ones((10, 10, 10), np.float32)))
        for k in range(3):
            demos.append(Demonstration(f"d{i}-{k}", i, _traj(float(rng.normal()))))
            motion.append(m)
    mo = np.array(motion)
    dtw = np.where(mo[:, None] == mo[None, :], 5.0, 30.0) + rng.uniform(0, 1, (len(mo), len(mo)))
    dtw = (dtw + dtw.T) / 2
    np.fill_diagonal(dtw, 0)
    return Dataset("paraphrase", folds, pairs, demos), dtw


def test_default_rows_are_unchanged() -> None:
    for name in ("lang-nn", "lang-grid-nn+mbr"):
        m = make_baseline(name)
        assert isinstance(m, NearestNeighbourMethod) and m.language == "bow" and m.name == name
        assert method_factory(name)().name == name


def test_settings_reach_the_baselines_and_name_the_row() -> None:
    spec = "lang-grid-nn+mbr  model.language=minilm"
    m = method_factory(spec)()
    assert isinstance(m, NearestNeighbourMethod)
    assert (m.language, m.decode, m.modality) == ("minilm", "mbr", "lang-grid")
    assert m.name == "lang-grid-nn+mbr model.language=minilm"
    assert make_baseline("lang-nn", **{"model.language": "both"}).name == "lang-nn model.language=both"


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("grid-nn model.language=minilm", "lang-nn and lang-grid-nn"),
        ("chance model.language=minilm", "lang-nn and lang-grid-nn"),
        ("lang-nn model.dropout=0.1", "unknown setting"),
        ("lang-nn model.language=glove", "glove"),
    ],
)
def test_bad_settings_fail_before_anything_runs(spec: str, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        method_factory(spec)


def test_similarities_are_the_encoder_cosine_or_the_mean() -> None:
    ds, dtw = paraphrase_dataset()
    split = make_splits(ds, ProtocolConfig(folds=(1,)), dtw)[0]
    sims = {}
    for language in ("bow", "minilm", "both"):
        m = make_baseline("lang-nn", **{"model.language": language})
        m.fit(split)
        sims[language] = m.similarity(split, split.test_pairs)
    z_test = embed_tokens([ds.pair_by_id[p].instruction.tokens for p in split.test_pairs])
    z_train = embed_tokens([ds.pair_by_id[p].instruction.tokens for p in m._train_pairs])
    np.testing.assert_allclose(sims["minilm"], z_test @ z_train.T, atol=1e-5)
    np.testing.assert_allclose(sims["both"], 0.5 * (sims["bow"] + sims["minilm"]), atol=1e-6)


def test_minilm_transfers_across_paraphrases_where_bow_cannot() -> None:
    ds, dtw = paraphrase_dataset()
    factories = [method_factory("lang-nn"), method_factory("lang-nn model.language=minilm")]
    res = evaluate(ds, factories, ProtocolConfig(folds=(1,)), dtw, False)
    acc = {n: r.aggregate("accuracy")[0] for n, r in res.methods.items()}
    assert acc["lang-nn model.language=minilm"] == 100.0
    assert acc["lang-nn"] < 100.0  # "the" alone ties every training pair: the medoid of both motions' demos
