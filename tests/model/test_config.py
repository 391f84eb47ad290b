"""Config dataclasses: JSON round trip, loud failures on unknown keys, the method variants."""

from __future__ import annotations

import pytest

from dme.model.config import RunConfig, config_for_method


def test_round_trip_and_override() -> None:
    cfg = RunConfig(fold=3).override(**{"train.t_s": 5, "model.dropout": 0.1, "dataset": "synthetic"})
    again = RunConfig.from_json(cfg.to_json())
    assert again == cfg
    assert again.train.t_s == 5.0 and isinstance(again.train.t_s, float) and again.fold == 3


def test_unknown_keys_fail_loudly() -> None:
    d = RunConfig().to_dict()
    d["train"]["learning_rate"] = 1.0
    with pytest.raises(KeyError, match=r"train\.learning_rate"):
        RunConfig.from_dict(d)
    with pytest.raises(KeyError):
        RunConfig().override(**{"model.width": 3})
    with pytest.raises(TypeError):
        RunConfig.from_dict({"train": {"batch_size": "big"}})
    with pytest.raises(ValueError):
        RunConfig().override(**{"train.margin": "huge"})


def test_variants_are_one_flag_each() -> None:
    base = RunConfig()
    assert config_for_method("dme").train == base.train
    assert config_for_method("dme-no-pretrain").train.pretrain == "none"
    assert config_for_method("dme-sda").train.pretrain == "sda"
    assert config_for_method("dme-lmnn").train.margin == "constant"
    assert config_for_method("sung2015").method == "sung2015"
    with pytest.raises(ValueError):
        config_for_method("dme-xl")


def test_mbr_suffix_is_the_variant_with_consensus_decoding() -> None:
    from dme.model.method import make_method

    for name in ("dme", "dme-lmnn", "sung2015"):
        plain, mbr = config_for_method(name), config_for_method(f"{name}+mbr")
        assert plain.train.decode == "argmax" and mbr.train.decode == "mbr"
        assert mbr.method == name  # dispatch (sung2015 vs DME, checkpoints) follows the variant
        assert mbr.override(**{"train.decode": "argmax"}) == plain
    m = make_method("sung2015+mbr", progress=False)
    assert m.name == "sung2015+mbr" and m.config.model.activation == "leaky_relu"
    for bad in ("dme+beam", "+mbr", "dme+"):
        with pytest.raises(ValueError, match="suffix"):
            config_for_method(bad)
    with pytest.raises(ValueError, match=r"train\.decode"):
        RunConfig().override(**{"train.decode": "beam"})
