"""Table I over seed replicates: the same methods run with several ``dme evaluate --seed`` values.

A seed sets both the validation hold-out (hence the training objects of each fold: the early-stopping split) and
the networks' initialisation, so a replicate is an honest re-run of the whole training; the five test folds stay
the same. A row's spread over seeds says how much of a difference between rows one run can show by itself.

    dme evaluate --dataset robobarista-derived --method dme --method dme-lmnn --seed 1 --out runs/seed1
    dme seeds runs/seed0 runs/seed1 runs/seed2 --out runs/seeds        # seeds.md, seeds.json, seeds.png

The command is ``dme seeds`` (dme/commands/seeds.py); this module holds the rows, the table and the plot.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dme.evaluation.report import row_key
from dme.evaluation.run import EvaluationResult


@dataclass(frozen=True)
class SeedRow:
    method: str
    seeds: list[int]
    accuracy: list[float]  # per seed: the 5-fold mean accuracy (%)
    dtw_per_instruction: list[float]  # per seed: the 5-fold mean

    def mean_std(self, values: list[float]) -> tuple[float, float]:
        v = np.asarray(values, np.float64)
        return float(v.mean()), float(v.std(ddof=1)) if len(v) > 1 else 0.0


def seed_rows(results: Sequence[EvaluationResult]) -> list[SeedRow]:
    """One row per method found in ``results`` (runs on the same data; one run per seed and method)."""
    if not results:
        raise ValueError("no runs given")
    first = results[0]
    by_method: dict[str, dict[int, tuple[float, float]]] = {}
    for r in results:
        if r.content_hash != first.content_hash:
            raise ValueError(f"runs on different data: {r.content_hash[:12]} vs {first.content_hash[:12]}")
        target, first_target = r.protocol.get("target", "auto"), first.protocol.get("target", "auto")
        if target != first_target:
            raise ValueError(f"runs with different targets (--target): {target} vs {first_target}")
        seed = int(r.protocol.get("seed", 0))
        for name, m in r.methods.items():
            if seed in by_method.setdefault(name, {}):
                raise ValueError(f"{name}: seed {seed} appears in two runs; pass each replicate once")
            by_method[name][seed] = (m.aggregate("accuracy")[0], m.aggregate("dtw_per_instruction")[0])
    names = sorted(by_method, key=row_key)  # the order of Table I: each +mbr row and row with settings after its own
    rows = []
    for n in names:
        seeds = sorted(by_method[n])
        rows.append(SeedRow(n, seeds, [by_method[n][s][0] for s in seeds], [by_method[n][s][1] for s in seeds]))
    return rows


def paired_seed_difference(a: SeedRow, b: SeedRow) -> tuple[list[int], list[float]]:
    """Seeds both rows ran with, and accuracy(a) − accuracy(b) per seed (points)."""
    common = sorted(set(a.seeds) & set(b.seeds))
    acc_a, acc_b = dict(zip(a.seeds, a.accuracy, strict=True)), dict(zip(b.seeds, b.accuracy, strict=True))
    return common, [acc_a[s] - acc_b[s] for s in common]


def markdown(rows: list[SeedRow], reference: str = "dme") -> str:
    lines = [
        "| Method | seeds | accuracy per seed (%) | accuracy, mean ± std over seeds (%) | DTW-MT per instruction, "
        "mean ± std over seeds |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        am, asd = r.mean_std(r.accuracy)
        dm, dsd = r.mean_std(r.dtw_per_instruction)
        per = " ".join(f"{v:.1f}" for v in r.accuracy)
        seeds = " ".join(map(str, r.seeds))
        lines.append(f"| {r.method} | {seeds} | {per} | {am:.1f} ± {asd:.1f} | {dm:.2f} ± {dsd:.2f} |")
    ref = next((r for r in rows if r.method == reference), None)
    if ref is not None and len(rows) > 1:
        lines += ["", f"Per-seed accuracy difference `{reference}` − method (points; same seed, same test folds):", ""]
        lines += ["| method | seeds | differences | mean ± std | seeds where it is ahead of / behind the reference |"]
        lines += ["|---|---|---|---|---|"]
        for r in rows:
            if r is ref:
                continue
            seeds, d = paired_seed_difference(ref, r)
            if not seeds:
                continue
            mean, std = float(np.mean(d)), float(np.std(d, ddof=1)) if len(d) > 1 else 0.0
            ahead, behind = sum(x < 0 for x in d), sum(x > 0 for x in d)
            diffs = " ".join(f"{x:+.1f}" for x in d)
            lines.append(f"| {r.method} | {len(seeds)} | {diffs} | {mean:+.1f} ± {std:.1f} | {ahead} / {behind} |")
    return "\n".join(lines) + "\n"


def plot(rows: list[SeedRow], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [r for r in rows if r.method not in ("chance", "oracle")]  # bounds, far off the scale of the rest
    fig, ax = plt.subplots(figsize=(7, 0.5 * len(rows) + 1.5))
    for i, r in enumerate(rows):
        ax.scatter(r.accuracy, [i] * len(r.accuracy), color="tab:blue", alpha=0.7, zorder=3)
        m, s = r.mean_std(r.accuracy)
        ax.errorbar([m], [i], xerr=[s], fmt="|", color="black", ms=18, capsize=4, zorder=4)
    ax.set_yticks(range(len(rows)), [r.method for r in rows])
    ax.set_xlabel("accuracy (%), 5-fold mean of one seed (dots); mean ± std over seeds (bar)")
    ax.set_title(title)
    ax.grid(axis="x", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)
