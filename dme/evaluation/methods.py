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
    unknown name, an unknown key or a setting a baseline does not take, before anything is trained. Baselines take
    ``model.language`` (``"lang-nn model.language=minilm"``, see :func:`dme.evaluation.baselines.make_baseline`)."""
    from dme.evaluation.baselines import BASELINES, make_baseline

    name, overrides = parse_method_spec(spec)
    row = " ".join(spec.split())
    if name in BASELINES:  # settings: model.language for the language NN baselines (make_baseline checks)
        try:
            make_baseline(name, seed=seed, **overrides)
        except ValueError as e:
            raise ValueError(f"method {spec!r}: {e}") from None
        return lambda: _named(make_baseline(name, seed=seed, **overrides), row)
    from dme.model.method import make_method  # trained methods: dme, dme-*, sung2015

    make_method(name, seed=seed, **overrides)  # unknown names and keys fail here, not after the first folds
    return lambda: make_method(name, seed=seed, **overrides).named(row)


def _named(method: Any, row: str) -> Any:
    method.name = row
    return method


def expand_methods(names: Sequence[str]) -> list[str]:
    """``all-baselines`` expanded to every baseline, whitespace normalised, duplicates dropped (first kept)."""
    from dme.evaluation.baselines import BASELINES

    out: list[str] = []
    for n in names:
        for m in BASELINES if n.strip() == "all-baselines" else (" ".join(n.split()),):
            if m not in out:
                out.append(m)
    return out
