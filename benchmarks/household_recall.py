"""Candidate recall on the household world's labelled views (the training world: drawers, doors, knobs, taps,
windows in RealSense-like 30k-point clouds), per part category, for an artifact's request-scene segmentation and
for variants of its settings; with ``--rank`` also the ranking of the views' instructions.

    python benchmarks/household_recall.py --artifact artifacts/default --objects 60 --seed 7
    python benchmarks/household_recall.py --variant fixed=link_spacings=0,normal_spacings=0
    python benchmarks/household_recall.py --rank --variant fixed=don_spacings=0   # + ranking of its instructions
    python benchmarks/household_recall.py --rank --ranking face_size_power=0      # a ranking constant changed

With ``--rank``, each view's instructions are also ranked (the artifact's segment database, as the service ranks
them) and the share of instructions with a candidate and with a right choice (IoU ≥ 0.5) is printed, overall and
per part category; ``--ranking KEY=VALUE`` changes a RankingConfig field for it.
Recall = share of the parts seen with at least ``--min-points`` points whose best candidate has IoU ≥ 0.5.
Prints a line per variant; ``--variant NAME=KEY=VALUE,...`` overrides fields of the segmentation
(a SegmentationConfig field, e.g. ``don_spacings``, or else one of its PanelConfig).
"""

from __future__ import annotations

import argparse
import collections
import time
from dataclasses import replace

import numpy as np

from dme.data.synthetic import SyntheticConfig, generate
from dme.segmentation.candidates import SegmentationConfig, candidate_iou, generate_candidates
from dme.segmentation.scoring import choose_parts_for_manual
from dme.utils.cli_args import parse_key_values
from index_builder import scene_path

SHOWN = ("door", "drawer", "sliding door", "window", "handle", "knob", "switch", "tap", "mixer")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--artifact", default="artifacts/default")
    ap.add_argument("--objects", type=int, default=60)
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--min-points", type=int, default=150)
    ap.add_argument("--rank", action="store_true", help="also rank each view's instructions (the artifact's ranking)")
    ap.add_argument("--ranking", action="append", default=[], help="KEY=VALUE: a RankingConfig field for --rank")
    ap.add_argument("--variant", action="append", default=[], help="NAME=KEY=VALUE,... (segmentation or panel fields)")
    args = ap.parse_args()
    db = scene_path.load_scene_artifact(args.artifact).segments
    if args.ranking:
        db.config = replace(db.config, **parse_key_values(args.ranking, "--ranking"))
    seg = replace(db.segmentation, threads=2)
    variants = {"served": seg}
    for v in args.variant:
        name, _, spec = v.partition("=")
        fields = {k: float(x) for k, x in (kv.split("=") for kv in spec.split(",") if kv)}
        top = {k: v for k, v in fields.items() if k in SegmentationConfig.__dataclass_fields__}
        panel = {k: v for k, v in fields.items() if k not in top}
        variants[name] = replace(seg, **top, panel=replace(seg.panel, **panel))
    ds = generate(SyntheticConfig(n_objects=args.objects, world="household", seed=args.seed))
    category = {(p.object_id, p.part_name): p.part.category for p in ds.pairs if p.part is not None}
    asked = collections.defaultdict(list)  # per view: (label, tokens) of each instruction about a part it shows
    for p in ds.pairs:
        if p.object_id in ds.scenes and p.part_name in ds.scenes[p.object_id].part_names:
            asked[p.object_id].append((ds.scenes[p.object_id].part_names.index(p.part_name), p.instruction.tokens))
    print(f"household world: {len(ds.scenes)} views (seed {args.seed}), parts with ≥ {args.min_points} points")
    for name, cfg in variants.items():
        hits: dict[str, list[int]] = collections.defaultdict(lambda: [0, 0])
        counts, secs, rank_secs = [], [], []
        ranked = np.zeros(3, np.int64)  # instructions, with a candidate (IoU ≥ 0.5), choosing one
        by_cat: dict[str, np.ndarray] = collections.defaultdict(lambda: np.zeros(3, np.int64))
        for oid, sc in ds.scenes.items():
            t0 = time.perf_counter()
            cands = generate_candidates(sc.points, sc.sensor_origin, replace(cfg, max_points=len(sc.points))).candidates
            secs.append(time.perf_counter() - t0)
            counts.append(len(cands))
            for label, part in enumerate(sc.part_names):
                mask = sc.labels == label
                if mask.sum() < args.min_points:
                    continue
                best = max((candidate_iou(c.indices, mask) for c in cands), default=0.0)
                h = hits[category.get((oid, part), part)]
                h[0] += 1
                h[1] += best >= 0.5
            if args.rank and asked[oid]:
                t0 = time.perf_counter()
                steps = [list(tokens) for _, tokens in asked[oid]]
                picks = choose_parts_for_manual(sc.points, cands, steps, db, sc.sensor_origin, threads=2)
                rank_secs.append(time.perf_counter() - t0)
                for (label, _), (ci, _) in zip(asked[oid], picks, strict=True):
                    ious = [candidate_iou(c.indices, sc.labels == label) for c in cands]
                    row = [1, max(ious, default=0.0) >= 0.5, bool(cands) and ious[ci] >= 0.5]
                    ranked += row
                    by_cat[category.get((oid, sc.part_names[label]), sc.part_names[label])] += row
        n, k = np.array(list(hits.values())).sum(axis=0)
        shown = " ".join(f"{c} {hits[c][1]}/{hits[c][0]}" for c in SHOWN if c in hits)
        print(f"{name}: recall {k}/{n} = {100 * k / n:.1f} % | {shown} | median {np.median(counts):.0f} candidates, "
              f"{1000 * np.median(secs):.0f} ms per view", flush=True)  # fmt: skip
        if args.rank:
            m, r, c = ranked
            print(f"  {m} instructions: a candidate for {100 * r / m:.1f} %, ranking {100 * c / m:.1f} %; ranking "
                  f"{1000 * np.median(rank_secs):.0f} ms per view", flush=True)  # fmt: skip
            cats = " ".join(f"{c} {by_cat[c][2]}/{by_cat[c][1]}/{by_cat[c][0]}" for c in SHOWN if c in by_cat)
            print(f"  right / with a candidate / instructions: {cats}", flush=True)


if __name__ == "__main__":
    main()
