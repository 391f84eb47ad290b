"""Methods by name for the harness: ``"dme+mbr train.pc_features=coarse"`` → a factory of fresh instances.

from dme.evaluation.methods import expand_methods, method_factory
factories = [method_factory(n, seed=0) for n in expand_methods(["all-baselines", "dme+mbr"])]
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from dme.utils.cli_args import parse_method_spec


def method_factory(spec: str, seed: int = 0) -> Callable[[], Any]:
    """A zero-argument factory for a method (a fresh instance per fold). ``spec`` is a method name, or a trained
    method's name followed by dotted config settings, ``"dme+mbr train.pc_features=coarse"``: the settings override
    the variant's config and the whole spec (whitespace normalised) names the row. Raises ``ValueError`` on an
    unknown name, a setting for a baseline, or an unknown key, before anything is trained."""
    from dme.evaluation.baselines import BASELINES, make_baseline

    name, overrides = parse_method_spec(spec)
    if name in BASELINES:
        if overrides:
            raise ValueError(f"method {spec!r}: settings apply to trained methods only ({name} is a baseline)")
        return lambda: make_baseline(name, seed=seed)
    from dme.model.method import make_method  # trained methods: dme, dme-*, sung2015

    row = " ".join(spec.split())
    make_method(name, seed=seed, **overrides)  # unknown names and keys fail here, not after the first folds
    return lambda: make_method(name, seed=seed, **overrides).named(row)


def expand_methods(names: Sequence[str]) -> list[str]:
    """``all-baselines`` expanded to every baseline, whitespace normalised, duplicates dropped (first kept)."""
    from dme.evaluation.baselines import BASELINES

    out: list[str] = []
    for n in names:
        for m in BASELINES if n.strip() == "all-baselines" else (" ".join(n.split()),):
            if m not in out:
                out.append(m)
    return out
