"""``dme evaluate --method``: names, ``+mbr`` and a trained method followed by config settings.

pytest tests/test_cli_methods.py
"""

from __future__ import annotations

import pytest

from dme.cli import main
from dme.evaluation.baselines import BASELINES
from dme.evaluation.methods import expand_methods, method_factory
from dme.evaluation.protocol import ProtocolConfig, make_splits
from dme.evaluation.report import row_key
from dme.utils.cli_args import parse_method_spec
from tests.model.conftest import encoding_dtw, tiny_dataset


def test_settings_override_the_variant_and_the_spec_names_the_row() -> None:
    m = method_factory("dme+mbr   train.pc_features=coarse train.use_scene=false", seed=3)()
    assert m.name == "dme+mbr train.pc_features=coarse train.use_scene=false"
    t = m.config.train
    assert (m.config.method, t.decode, t.pc_features, t.use_scene, t.seed) == ("dme", "mbr", "coarse", False, 3)
    lmnn = method_factory("dme-lmnn model.dropout=0.1")()
    assert (lmnn.config.train.margin, lmnn.config.model.dropout) == ("constant", 0.1)
    assert method_factory("dme")().name == "dme" and method_factory("lang-nn")().name == "lang-nn"


def test_parse_method_spec_shared_with_the_sweeps() -> None:
    assert parse_method_spec("dme+mbr  train.t_s=5 train.pretrain=sda") == (
        "dme+mbr",
        {"train.t_s": 5, "train.pretrain": "sda"},
    )
    assert parse_method_spec("lang-nn") == ("lang-nn", {})
    with pytest.raises(SystemExit, match=r"setting 'dme train\.t_s'"):
        parse_method_spec("dme train.t_s", "setting")


def test_the_settings_reach_the_trained_network() -> None:
    ds = tiny_dataset(with_parts=True)
    split = make_splits(ds, ProtocolConfig(seed=0, folds=(1,)), encoding_dtw(ds))[0]
    quick = "train.max_epochs=1 train.pretrain=none train.progress=false"
    plain = method_factory(f"dme {quick}")()
    coarse = method_factory(f"dme {quick} train.pc_features=coarse")()
    plain.fit(split)
    coarse.fit(split)
    assert plain.trained is not None and coarse.trained is not None
    assert (plain.trained.norm.pc_features, plain.trained.network.config.pc_dim) == ("compact", 2000)
    assert (coarse.trained.norm.pc_features, coarse.trained.network.config.pc_dim) == ("coarse", 1000)


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("lang-grid-nn train.t_s=5", "trained methods only"),
        ("dme train.no_such_key=1", "no_such_key"),
        ("dme train.t_s", "expected KEY=VALUE"),
        ("dme-nope", "unknown method"),
        ("dme+mbr train.decode=beam", "decode"),
    ],
)
def test_bad_specs_fail_before_anything_is_loaded_or_trained(spec: str, message: str) -> None:
    with pytest.raises((SystemExit, KeyError, ValueError), match=message):
        method_factory(spec)
    with pytest.raises(SystemExit, match=message):  # the CLI says so before loading the dataset
        main(["evaluate", "--dataset", "synthetic", "--synthetic-objects", "99999", "--method", spec, "--quiet"])


def test_expand_methods_normalises_whitespace_and_keeps_the_first_of_duplicates() -> None:
    got = expand_methods(["dme", " dme+mbr  train.t_s=5 ", "dme+mbr train.t_s=5", "all-baselines", "lang-nn"])
    assert got == ["dme", "dme+mbr train.t_s=5", *BASELINES]


def test_a_row_with_settings_sorts_right_after_its_method() -> None:
    names = ["dme+mbr train.t_s=5", "dme", "lang-grid-nn+mbr", "dme+mbr", "dme train.t_s=5", "dme-lmnn", "zzz"]
    assert sorted(names, key=row_key) == [
        "lang-grid-nn+mbr",
        "dme-lmnn",
        "dme",
        "dme train.t_s=5",
        "dme+mbr",
        "dme+mbr train.t_s=5",
        "zzz",
    ]
