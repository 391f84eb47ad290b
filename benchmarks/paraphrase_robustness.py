"""Paraphrase robustness: accuracy per rewording kind (dme.data.paraphrase) for the bag of words and the encoder.

Two sets, each scored on its original instructions and on the same instructions reworded by every kind:

* ``synthetic`` — the 5-fold protocol of ``dme evaluate`` (expert targets, DTW-MT < 10, mean over folds). Each
  method is fitted once per fold on the original training instructions; only the test pairs' instructions are
  reworded. Methods: ``--methods`` specs of ``dme evaluate`` (default: ``lang-nn`` under ``model.language=bow``
  and ``=minilm``). ``unseen_word`` draws words outside the whole dataset's vocabulary (so outside every fold's).
* ``scenes`` — the real-asset scene benchmark's val split (``dme build-scenes``): ranking accuracy (chosen
  candidate IoU ≥ 0.5 with the instructed part) of the scene path (:mod:`index_builder.scene_path`) of a bow
  artifact and a minilm artifact (``dme build-index --ranking-language minilm``) built with the same segmentation,
  so both rank the same candidates. ``unseen_word`` draws words outside both artifacts' training vocabularies.

    python benchmarks/paraphrase_robustness.py --set synthetic --out runs/paraphrase/synthetic.json
    python benchmarks/paraphrase_robustness.py --set synthetic --folds 1 --methods "dme train.max_epochs=1" \
        "dme model.language=minilm train.max_epochs=1"             # trained methods: one fit per fold and spec
    python benchmarks/paraphrase_robustness.py --set scenes --bow-artifact artifacts/default \\
        --minilm-artifact artifacts/minilm --every 2 --out runs/paraphrase/scenes.json

Prints one markdown table per set and method pair (kind, n, changed, bow acc, bow drop, minilm acc, minilm drop;
drops in points, original − reworded) and writes the per-item results to ``--out`` (JSON).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from dme.data.dataset import Dataset
from dme.data.paraphrase import KINDS, reword
from dme.data.types import Instruction
from dme.language import tokenize

VARIANTS = ("original", *KINDS)


def _text(ins: Instruction) -> str:
    return ins.text if ins.text else " ".join(ins.tokens)


def reworded_dataset(ds: Dataset, kind: str, seed: int, vocabulary: Sequence[str]) -> tuple[Dataset, int]:
    """``ds`` with every pair's instruction reworded by ``kind`` (the same demos, folds and scenes), and how many
    instructions changed."""
    pairs, changed = [], 0
    for p in ds.pairs:
        old = _text(p.instruction)
        new = reword(old, kind, seed, vocabulary)
        changed += new != " ".join(tokenize(old))
        pairs.append(replace(p, instruction=Instruction(text=new)))
    out = Dataset(
        name=ds.name,
        folds=ds.folds,
        pairs=pairs,
        demos=ds.demos,
        manuals=ds.manuals,
        scenes=ds.scenes,
        description=ds.description,
        extras=ds.extras,
    )
    return out, changed


def synthetic_robustness(
    methods: Sequence[str],
    seed: int,
    dataset: str = "synthetic",
    ds: Dataset | None = None,
    dtw: Any = None,
    folds: tuple[int, ...] | None = None,
) -> dict[str, Any]:
    """Per method and variant: fold accuracies (%) and the number of test pairs (see the module docstring);
    ``ds`` / ``dtw``: a loaded dataset and its DTW-MT matrix instead of ``dataset`` by name (tests); ``folds``:
    only these folds (default all)."""
    from dme.data import load_dataset
    from dme.evaluation.methods import method_factory
    from dme.evaluation.protocol import ProtocolConfig, dataset_dtw_matrix, make_splits
    from dme.evaluation.run import score_fold

    ds = load_dataset(dataset) if ds is None else ds
    vocabulary = sorted({w for p in ds.pairs for w in p.instruction.tokens})
    variants: dict[str, Dataset] = {"original": ds}
    changed = {"original": 0}
    for kind in KINDS:
        variants[kind], changed[kind] = reworded_dataset(ds, kind, seed, vocabulary)
    dtw = dataset_dtw_matrix(ds, progress=False) if dtw is None else dtw
    splits = make_splits(ds, ProtocolConfig(seed=0, folds=folds), dtw)
    factories = {m: method_factory(m, seed=0) for m in methods}
    acc: dict[str, dict[str, list[float]]] = {m: {v: [] for v in VARIANTS} for m in methods}
    hits: dict[str, dict[str, list[bool]]] = {m: {v: [] for v in VARIANTS} for m in methods}
    for split in splits:
        for m, factory in factories.items():
            t0 = time.perf_counter()
            method = factory()
            method.fit(split)
            for v in VARIANTS:
                s = replace(split, dataset=variants[v])
                picks = np.asarray(method.predict(s, s.test_pairs), np.int64)
                res, preds = score_fold(s, method, picks, 0.0, 0.0)
                acc[m][v].append(res.accuracy)
                hits[m][v].extend(bool(p["dtw_mt"] < 10.0) for p in preds)
            print(f"fold {split.fold} {m}: {time.perf_counter() - t0:.1f} s", file=sys.stderr, flush=True)
    n = sum(len(s.test_pairs) for s in splits)
    return {
        "set": ds.name,
        "seed": seed,
        "folds": [s.fold for s in splits],
        "n": n,
        "changed": changed,
        "methods": {
            m: {v: {"accuracy": float(np.mean(acc[m][v])), "folds": acc[m][v], "hits": hits[m][v]} for v in VARIANTS}
            for m in methods
        },
    }


def memoise_grid_similarities(db: Any) -> None:
    """Keep ``db``'s last grid-similarity matrix: the ranking asks for it once per instruction with the same
    candidate grids (one object per ranking call), and it does not depend on the instruction. Same values."""
    compute = type(db).grid_similarities
    last: dict[str, Any] = {}

    def cached(grids: Any) -> Any:
        if last.get("grids") is not grids:
            last["grids"], last["sim"] = grids, compute(db, grids)
        return last["sim"]

    db.grid_similarities = cached


def scene_robustness(
    artifacts: dict[str, str], scenes_dir: str, seed: int, every: int = 1, split: str = "val"
) -> dict[str, Any]:
    """Per artifact (language) and variant: ranking accuracy on the scene set's ``split`` (every ``every``-th
    scene), each scene segmented once with the first artifact's segmentation (all must share it)."""
    from dme.data.scene_set import load_scene_set
    from index_builder import scene_path
    from index_builder.evaluate_scenes import IOU_OK, iou

    arts = {lang: scene_path.load_scene_artifact(path) for lang, path in artifacts.items()}
    for a in arts.values():
        memoise_grid_similarities(a.segments)
    from dme.segmentation.candidates import SegmentationConfig

    # what scene_path.segment runs: the database's segmentation (the default where none is recorded), its own
    # thread count and point cap
    segs = {
        lang: replace(a.segments.segmentation or SegmentationConfig(), threads=1, max_points=1)  # type: ignore[union-attr]
        for lang, a in arts.items()
    }
    first = next(iter(segs.values()))
    if any(s != first for s in segs.values()):
        raise SystemExit(f"the artifacts segment scenes differently ({segs}); build them with the same segmentation")
    vocabulary: set[str] = set()
    for a in arts.values():
        vocabulary.update(a.segments.vocab.words)  # type: ignore[union-attr]
        model_vocab = getattr(a.model, "vocab", None)  # the DME checkpoint's bag of words, where it has one
        if model_vocab is not None:
            vocabulary.update(model_vocab.words)
    scenes = load_scene_set(scenes_dir, split=split)[::every]
    hits: dict[str, dict[str, list[bool]]] = {lang: {v: [] for v in VARIANTS} for lang in arts}
    picked: dict[str, dict[str, list[int]]] = {lang: {v: [] for v in VARIANTS} for lang in arts}  # candidate index
    segmented: list[bool] = []  # some candidate has IoU ≥ 0.5 with the instructed part
    changed = dict.fromkeys(VARIANTS, 0)
    items: list[dict[str, Any]] = []
    t_all = time.perf_counter()
    scene_texts = [
        {
            v: [ins.text if v == "original" else reword(ins.text, v, seed, vocabulary) for ins in sc.instructions]
            for v in VARIANTS
        }
        for sc in scenes
    ]
    if any(a.segments.config.language != "bow" for a in arts.values()):  # type: ignore[union-attr]
        # encode every text once, in batches: the ranking then finds each in the encoder's memo instead of
        # encoding one instruction at a time (the string is the one the ranking builds: tokens joined)
        from dme.language_encoder import embed_texts, encoder_text

        unique = sorted({encoder_text(tokenize(t)) for st in scene_texts for ts in st.values() for t in ts})
        embed_texts(unique)
        print(f"{len(unique)} texts encoded in {time.perf_counter() - t_all:.0f} s", file=sys.stderr, flush=True)
    for k, (sc, texts) in enumerate(zip(scenes, scene_texts, strict=True)):
        origin = np.asarray(sc.sensor_origin, np.float64)
        cands = scene_path.segment(sc.points, origin, artifact=next(iter(arts.values())))
        for v in KINDS:
            changed[v] += sum(a != " ".join(tokenize(b.text)) for a, b in zip(texts[v], sc.instructions, strict=True))
        flat = [t for v in VARIANTS for t in texts[v]]  # one ranking call per scene and artifact
        masks = [sc.mask(ins.part_label) for ins in sc.instructions]
        ious = np.array([[iou(c.indices, m) for c in cands] for m in masks]).reshape(len(masks), len(cands))
        segmented.extend(bool(len(cands)) and bool(r.max() >= IOU_OK) for r in ious)
        for lang, art in arts.items():
            choices = scene_path.choose(art, cands, sc.points, origin, flat) if cands else [(None, 0.0)] * len(flat)
            for j, v in enumerate(VARIANTS):
                for i in range(len(masks)):
                    cand, _ = choices[j * len(masks) + i]
                    ci = -1 if cand is None else scene_path.candidate_index(cands, cand)
                    picked[lang][v].append(ci)
                    hits[lang][v].append(bool(ci >= 0 and ious[i, ci] >= IOU_OK))
        for i, ins in enumerate(sc.instructions):
            items.append({"scene": sc.id, "part_label": ins.part_label, **{v: texts[v][i] for v in VARIANTS}})
        print(
            f"scene {k + 1}/{len(scenes)} {sc.id}: {len(cands)} candidates, {time.perf_counter() - t_all:.0f} s",
            file=sys.stderr,
            flush=True,
        )
    return {
        "set": f"{scenes_dir} {split}",
        "seed": seed,
        "every": every,
        "scenes": len(scenes),
        "n": len(items),
        "changed": changed,
        "artifacts": artifacts,
        "segmented": int(sum(segmented)),
        "methods": {
            lang: {
                v: {
                    "accuracy": _pct(h[v]),
                    # among the instructions whose part some candidate covers (ranking given segmentation)
                    "accuracy_given_segmentation": _pct([x for x, ok in zip(h[v], segmented, strict=True) if ok]),
                    # the same candidate as for the original instruction
                    "same_choice": _pct(
                        [a == b for a, b in zip(picked[lang][v], picked[lang]["original"], strict=True)]
                    ),
                    "hits": h[v],
                    "picked": picked[lang][v],
                }
                for v in VARIANTS
            }
            for lang, h in hits.items()
        },
        "items": items,
    }


def _pct(flags: Sequence[bool]) -> float:
    return 100.0 * float(np.mean(flags)) if len(flags) else 0.0


def scene_table(report: dict[str, Any]) -> str:
    """Markdown for the scene set: ranking accuracy given segmentation and the share of unchanged choices."""
    m = report["methods"]
    lines = [
        "| kind | n given seg. | bow acc. given seg. % | drop | minilm acc. given seg. % | drop | "
        "bow same choice % | minilm same choice % |",
        "|---|---|---|---|---|---|---|---|",
    ]
    key = "accuracy_given_segmentation"
    for v in VARIANTS:
        a, b = m["bow"][v][key], m["minilm"][v][key]
        da, db = m["bow"]["original"][key] - a, m["minilm"]["original"][key] - b
        drop = ("", "") if v == "original" else (f"{da:+.1f}", f"{db:+.1f}")
        lines.append(
            f"| {v} | {report['segmented']} | {a:.1f} | {drop[0]} | {b:.1f} | {drop[1]} | "
            f"{m['bow'][v]['same_choice']:.1f} | {m['minilm'][v]['same_choice']:.1f} |"
        )
    return "\n".join(lines)


def table(report: dict[str, Any], bow: str, minilm: str) -> str:
    """Markdown: kind, n, changed, bow acc, bow drop, minilm acc, minilm drop (points; drop = original − kind)."""
    m = report["methods"]
    lines = [
        f"| kind | n | changed | {bow} acc. % | drop | {minilm} acc. % | drop |",
        "|---|---|---|---|---|---|---|",
    ]
    for v in VARIANTS:
        a, b = m[bow][v]["accuracy"], m[minilm][v]["accuracy"]
        da, db = m[bow]["original"]["accuracy"] - a, m[minilm]["original"]["accuracy"] - b
        drop = ("", "") if v == "original" else (f"{da:+.1f}", f"{db:+.1f}")
        changed = "" if v == "original" else str(report["changed"][v])
        lines.append(f"| {v} | {report['n']} | {changed} | {a:.1f} | {drop[0]} | {b:.1f} | {drop[1]} |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--set", choices=("synthetic", "scenes"), required=True)
    ap.add_argument("--seed", type=int, default=0, help="rewording seed (default 0)")
    ap.add_argument(
        "--methods",
        nargs="+",
        default=["lang-nn", "lang-nn model.language=minilm"],
        help="synthetic: method specs, in pairs (bow, minilm) for the tables",
    )
    ap.add_argument("--folds", default=None, help="synthetic: comma list of folds (default all)")
    ap.add_argument("--bow-artifact", default="artifacts/default")
    ap.add_argument("--minilm-artifact", default=None, help="an artifact built with --ranking-language minilm")
    ap.add_argument("--scenes", default=".cache/dme/scene-bench")
    ap.add_argument("--every", type=int, default=1, help="scenes: every n-th val scene (default all)")
    ap.add_argument("--out", default=None, help="JSON report")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    if args.set == "synthetic":
        if len(args.methods) % 2:
            raise SystemExit("--methods: give them in pairs (bow spec, minilm spec)")
        folds = tuple(int(f) for f in args.folds.split(",")) if args.folds else None
        report = synthetic_robustness(args.methods, args.seed, folds=folds)
        pairs = list(zip(args.methods[::2], args.methods[1::2], strict=True))
    else:
        if not args.minilm_artifact:
            raise SystemExit("--set scenes needs --minilm-artifact (dme build-index --ranking-language minilm)")
        if args.every < 1:
            raise SystemExit("--every must be ≥ 1")
        report = scene_robustness(
            {"bow": args.bow_artifact, "minilm": args.minilm_artifact}, args.scenes, args.seed, args.every
        )
        pairs = [("bow", "minilm")]
    report["wall_seconds"] = round(time.perf_counter() - t0, 1)
    for bow, minilm in pairs:
        print(f"\n{report['set']} (seed {args.seed}): {bow} vs {minilm}\n")
        print(table(report, bow, minilm))
    if args.set == "scenes":
        print("\n" + scene_table(report))
    print(f"\n{report['wall_seconds']} s")
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
