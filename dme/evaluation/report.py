"""Table I as Markdown, the JSON report with every prediction, and the accuracy-vs-threshold plot."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np

from dme.evaluation.paired import default_comparisons, markdown_section
from dme.evaluation.run import ACCURACY_THRESHOLD, CURVE_THRESHOLDS, EvaluationResult

# Table I of the paper (docs/method.md §6): (per manual, per instruction, accuracy %) as (mean, std).
PAPER_TABLE_I: dict[str, tuple[str, tuple[float, float] | None, tuple[float, float], tuple[float, float]]] = {
    "chance": ("chance", (28.0, 0.8), (27.8, 0.6), (11.2, 1.0)),
    "sung2015": ("Sung et al. [ISRR]", (13.0, 1.3), (12.2, 1.1), (60.0, 5.1)),
    "dme-lmnn": ("LMNN-like cost", (15.4, 1.8), (14.7, 1.6), (55.5, 5.3)),
    "dme-no-pretrain": ("Ours w/o pretraining", (13.2, 1.4), (12.4, 1.0), (54.2, 6.0)),
    "dme-sda": ("Ours with SDA", (11.5, 0.6), (11.1, 0.6), (62.6, 5.8)),
    "dme-no-multiseg": ("Ours w/o Mult. Seg", (11.0, 0.8), (10.5, 0.7), (65.1, 4.9)),
    "dme": ("Our Model", (10.3, 0.8), (9.9, 0.5), (68.4, 5.2)),
}

ROW_ORDER = (
    "chance",
    "oracle",
    "lang-nn",
    "grid-nn",
    "lang-grid-nn",
    "sung2015",
    "dme-lmnn",
    "dme-no-pretrain",
    "dme-sda",
    "dme-no-multiseg",
    "dme",
)


def row_key(name: str) -> tuple[int, str]:
    """Table order: ROW_ORDER, each ``X+mbr`` right after its ``X`` and a row with settings (``"dme+mbr
    train.pc_features=coarse"``) right after the row without them; unknown names last."""
    base = name.split(" ", 1)[0].partition("+")[0]
    return (ROW_ORDER.index(base) if base in ROW_ORDER else len(ROW_ORDER), name)


def _pm(mean: float, std: float) -> str:
    return f"{mean:.1f} ± {std:.1f}"


def _paper_cell(v: tuple[float, float] | None) -> str:
    return "–" if v is None else _pm(*v)


def markdown_table(result: EvaluationResult) -> str:
    names = sorted(result.methods, key=row_key)
    ds = result.dataset
    expert = ds.get("expert_demos") and result.protocol.get("target", "auto") == "auto"
    target = "expert demo" if expert else "medoid crowd demo"
    lines = [
        f"Dataset `{ds['name']}` ({ds['objects']} objects, {ds['pairs']} pairs, {ds['crowd_demos']} crowd demos); "
        f"5-fold CV by object, target = {target}; mean ± std over folds.",
        "",
        "| Method | DTW-MT per manual | DTW-MT per instruction | Accuracy per instruction (%) "
        "| Paper: manual | Paper: instruction | Paper: accuracy (%) |",
        "|---|---|---|---|---|---|---|",
    ]
    for n in names:
        m = result.methods[n]
        paper = PAPER_TABLE_I.get(n)
        cells = [_pm(*m.aggregate(k)) for k in ("dtw_per_manual", "dtw_per_instruction", "accuracy")]
        pcells = ["–", "–", "–"] if paper is None else [_paper_cell(paper[1]), _pm(*paper[2]), _pm(*paper[3])]
        lines.append(f"| {n} | " + " | ".join(cells + pcells) + " |")
    lines += [
        "",
        f"Accuracy = share of test pairs with DTW-MT < {ACCURACY_THRESHOLD:g}. Wall time {result.wall_seconds:.1f} s "
        f"(all-pairs DTW-MT {result.dtw_seconds:.1f} s). Data hash `{result.content_hash[:16]}`.",
    ]
    return "\n".join(lines) + "\n" + markdown_section(default_comparisons(result.methods))


def plot_accuracy_curve(result: EvaluationResult, path: str | Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    names = sorted(result.methods, key=row_key)
    for n in names:
        style = "--" if n in ("chance", "oracle") else ":" if n.endswith("+mbr") else "-"
        ax.plot(CURVE_THRESHOLDS, result.methods[n].curve(), style, label=n)
    ax.axvline(ACCURACY_THRESHOLD, color="grey", lw=0.8, ls=":")
    ax.set_xlabel("DTW-MT threshold")
    ax.set_ylabel("accuracy (%)  [share of test pairs below threshold]")
    ax.set_title(f"Accuracy vs threshold — {result.dataset['name']} (mean over folds)")
    ax.set_ylim(0, 100)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _atomic_write_text(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    with os.fdopen(fd, "w") as f:
        f.write(text)
    os.replace(tmp, path)


def write_report(result: EvaluationResult, out_dir: str | Path) -> dict[str, Path]:
    """Write ``table.md``, ``report.json`` (every prediction) and ``accuracy_vs_threshold.png``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"table": out / "table.md", "json": out / "report.json", "plot": out / "accuracy_vs_threshold.png"}
    _atomic_write_text(paths["table"], markdown_table(result))
    _atomic_write_text(paths["json"], json.dumps(result.to_json(), indent=1, default=_json_default))
    plot_accuracy_curve(result, paths["plot"])
    return paths


def _json_default(o: object) -> object:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, frozenset | set | tuple):
        return sorted(o) if isinstance(o, frozenset | set) else list(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
