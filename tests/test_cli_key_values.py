"""``KEY=VALUE`` parsing shared by ``dme train --set``, ``dme build-index --dataset-option`` and the sweep.

pytest tests/test_cli_key_values.py
"""

from __future__ import annotations

import pytest

from dme.utils.cli_args import parse_key_values


def test_values_are_json_when_they_parse_and_strings_otherwise() -> None:
    items = ["train.t_s=5", "train.delta_scale=0.03", "train.pair_balanced=true", "train.pretrain=sda"]
    got = parse_key_values([*items, 'x="a=b"', "l=[1,2]"], "--set")
    assert got == {
        "train.t_s": 5,
        "train.delta_scale": 0.03,
        "train.pair_balanced": True,
        "train.pretrain": "sda",
        "x": "a=b",
        "l": [1, 2],
    }
    assert parse_key_values(["k=a=b"], "--set") == {"k": "a=b"}  # split at the first "="


@pytest.mark.parametrize("bad", ["train.t_s", "=5"])
def test_an_item_without_key_or_equals_sign_exits_naming_the_flag(bad: str) -> None:
    with pytest.raises(SystemExit, match="--dataset-option"):
        parse_key_values([bad], "--dataset-option")
