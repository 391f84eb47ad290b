"""Run methods through the cross-validation and score them the way Table I does.

    dme evaluate --dataset robobarista-derived --method chance --method lang-grid-nn
    dme evaluate --dataset synthetic --method all-baselines --out runs/synthetic

Metrics per fold (then mean ± std over folds, std with ddof=0):
* DTW-MT per instruction — mean over the fold's test pairs of DTW-MT(pick, target);
* accuracy per instruction — share of test pairs with DTW-MT < 10 (%);
* DTW-MT per manual — mean over manuals of the mean over their steps; datasets without manuals (the real
  pack has no manual grouping) fall back to one group per object.
Chance is scored by its expectation over the pool (see :mod:`dme.evaluation.baselines`).
"""

from __future__ import annotations

import time
from collections import defaultdict
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from tqdm import tqdm

from dme.data.dataset import Dataset
from dme.evaluation.protocol import FoldSplit, Method, ProtocolConfig, dataset_dtw_matrix, make_splits

ACCURACY_THRESHOLD = 10.0
CURVE_THRESHOLDS = np.arange(0.0, 40.5, 0.5)


@dataclass
class FoldResult:
    fold: int
    n_test_pairs: int
    dtw_per_instruction: float
    accuracy: float  # %
    dtw_per_manual: float
    curve: list[float]  # accuracy (%) at each of CURVE_THRESHOLDS
    fit_seconds: float
    predict_seconds: float
    chosen: dict[str, float] = field(default_factory=dict)  # settings the method chose on validation data


@dataclass
class MethodResult:
    name: str
    folds: list[FoldResult] = field(default_factory=list)
    predictions: list[dict[str, Any]] = field(default_factory=list)

    def aggregate(self, key: str) -> tuple[float, float]:
        values = np.array([getattr(f, key) for f in self.folds], np.float64)
        return float(values.mean()), float(values.std())

    def curve(self) -> np.ndarray:
        return np.mean([f.curve for f in self.folds], axis=0)


@dataclass
class EvaluationResult:
    dataset: dict[str, Any]
    content_hash: str
    protocol: dict[str, Any]
    methods: dict[str, MethodResult]
    wall_seconds: float = 0.0
    dtw_seconds: float = 0.0

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "dataset": self.dataset,
            "content_hash": self.content_hash,
            "protocol": self.protocol,
            "wall_seconds": self.wall_seconds,
            "dtw_matrix_seconds": self.dtw_seconds,
            "accuracy_threshold": ACCURACY_THRESHOLD,
            "curve_thresholds": CURVE_THRESHOLDS.tolist(),
            "methods": {},
        }
        for name, m in self.methods.items():
            summary = {k: dict(zip(("mean", "std"), m.aggregate(k), strict=True)) for k in _METRICS}
            out["methods"][name] = {
                "summary": summary,
                "folds": [asdict(f) for f in m.folds],
                "predictions": m.predictions,
            }
        return out

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> EvaluationResult:
        """Rebuild a result from its ``report.json`` (to merge runs of different methods into one table)."""
        methods = {
            name: MethodResult(name, [FoldResult(**f) for f in m["folds"]], list(m["predictions"]))
            for name, m in d["methods"].items()
        }
        return cls(
            dataset=d["dataset"],
            content_hash=d["content_hash"],
            protocol={"target": "auto", **d["protocol"]},  # reports from before ProtocolConfig.target
            methods=methods,
            wall_seconds=float(d.get("wall_seconds", 0.0)),
            dtw_seconds=float(d.get("dtw_matrix_seconds", 0.0)),
        )


def merge_results(results: Sequence[EvaluationResult]) -> EvaluationResult:
    """One table from several runs on the same data and protocol (a later run's method replaces an earlier)."""
    if not results:
        raise ValueError("nothing to merge")
    first = results[0]
    for r in results[1:]:
        if r.content_hash != first.content_hash or r.protocol != first.protocol:
            raise ValueError(
                f"cannot merge runs on different data or protocols: {r.content_hash[:12]} {r.protocol} vs "
                f"{first.content_hash[:12]} {first.protocol}"
            )
    methods: dict[str, MethodResult] = {}
    for r in results:
        methods.update(r.methods)
    return EvaluationResult(
        dataset=first.dataset,
        content_hash=first.content_hash,
        protocol=first.protocol,
        methods=methods,
        wall_seconds=sum(r.wall_seconds for r in results),
        dtw_seconds=first.dtw_seconds,
    )


_METRICS = ("dtw_per_manual", "dtw_per_instruction", "accuracy")


def _groups(ds: Dataset) -> list[list[int]]:
    """Pair-id groups for the per-manual metric: the manuals, else one group per object."""
    if ds.manuals:
        return [list(m.steps) for m in ds.manuals]
    by_object: dict[str, list[int]] = defaultdict(list)
    for p in ds.pairs:
        by_object[p.object_id].append(p.pair_id)
    return list(by_object.values())


def score_fold(
    split: FoldSplit, method: Method, picks: np.ndarray, fit_s: float, predict_s: float
) -> tuple[FoldResult, list[dict[str, Any]]]:
    ds, targets = split.dataset, split.test_targets
    if hasattr(method, "expected_dtw"):  # chance: expectation over the pool
        full = method.expected_dtw(split, targets)
        per_pair = full.mean(axis=1)
        acc_at = lambda t: float(np.mean(full < t)) * 100.0  # noqa: E731
    else:
        per_pair = split.dtw[targets, picks]
        acc_at = lambda t: float(np.mean(per_pair < t)) * 100.0  # noqa: E731
    by_pair = dict(zip(split.test_pairs, per_pair, strict=True))
    in_fold = [[by_pair[p] for p in g if p in by_pair] for g in _groups(ds)]
    manual_means = [np.mean(g) for g in in_fold if g]
    result = FoldResult(
        fold=split.fold,
        n_test_pairs=len(split.test_pairs),
        dtw_per_instruction=float(per_pair.mean()),
        accuracy=acc_at(ACCURACY_THRESHOLD),
        dtw_per_manual=float(np.mean(manual_means)),
        curve=[acc_at(t) for t in CURVE_THRESHOLDS],
        fit_seconds=fit_s,
        predict_seconds=predict_s,
    )
    predictions = [
        {
            "fold": split.fold,
            "pair_id": int(p),
            "object": ds.pair_by_id[p].object_id,
            "target_demo_id": ds.demos[int(t)].demo_id,
            "picked_demo_id": ds.demos[int(k)].demo_id,
            "dtw_mt": float(d),
            "dtw_mt_of_pick": float(split.dtw[int(t), int(k)]),
        }
        for p, t, k, d in zip(split.test_pairs, targets, picks, per_pair, strict=True)
    ]
    return result, predictions


def evaluate(
    ds: Dataset,
    methods: Sequence[Method] | Sequence[Callable[[], Method]],
    config: ProtocolConfig | None = None,
    dtw: np.ndarray | None = None,
    progress: bool = True,
) -> EvaluationResult:
    """Cross-validate every method on ``ds``. ``methods`` are instances or zero-argument factories (a
    factory gives each fold a fresh method, which trained models need)."""
    config = config or ProtocolConfig()
    t0 = time.perf_counter()
    if dtw is None:
        dtw = dataset_dtw_matrix(ds, progress=progress)
    dtw_s = time.perf_counter() - t0
    splits = make_splits(ds, config, dtw)
    results: dict[str, MethodResult] = {}
    bar = tqdm(total=len(splits) * len(methods), desc=f"evaluate {ds.name}", disable=not progress, unit="fold")
    for split in splits:
        for m in methods:
            method: Method = m() if callable(m) and not hasattr(m, "predict") else m  # type: ignore[assignment]
            bar.set_postfix_str(f"fold {split.fold} {method.name}")
            t = time.perf_counter()
            method.fit(split)
            fit_s = time.perf_counter() - t
            t = time.perf_counter()
            picks = np.asarray(method.predict(split, split.test_pairs), np.int64)
            predict_s = time.perf_counter() - t
            if picks.shape != (len(split.test_pairs),):
                raise ValueError(f"{method.name}: predicted {picks.shape} picks for {len(split.test_pairs)} pairs")
            if not np.isin(picks, split.pool).all():
                raise ValueError(f"{method.name}: picked a trajectory outside the training pool")
            fold_result, preds = score_fold(split, method, picks, fit_s, predict_s)
            if hasattr(method, "chosen_settings"):
                fold_result.chosen = method.chosen_settings()
            res = results.setdefault(method.name, MethodResult(method.name))
            res.folds.append(fold_result)
            res.predictions.extend(preds)
            bar.update()
            if progress:
                tqdm.write(
                    f"fold {split.fold} {method.name:>16}: DTW-MT {fold_result.dtw_per_instruction:6.2f}  "
                    f"acc {fold_result.accuracy:5.1f}%  ({len(split.test_pairs)} pairs, fit {fit_s:.1f}s)"
                    + "".join(f"  {k}={v:g}" for k, v in fold_result.chosen.items())
                )
    bar.close()
    return EvaluationResult(
        dataset=ds.summary(),
        content_hash=ds.content_hash,
        protocol=asdict(config),
        methods=results,
        wall_seconds=time.perf_counter() - t0,
        dtw_seconds=dtw_s,
    )
