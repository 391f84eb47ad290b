"""Candidate recall on the household world's labelled views (the training world: drawers, doors, knobs, taps,
windows in RealSense-like 30k-point clouds), per part category, for an artifact's request-scene segmentation and
for variants of its panel settings.

    python benchmarks/household_recall.py --artifact artifacts/default --objects 60 --seed 7
    python benchmarks/household_recall.py --variant fixed=link_spacings=0,normal_spacings=0

Recall = share of the parts seen with at least ``--min-points`` points whose best candidate has IoU ≥ 0.5.
Prints a line per variant; ``--variant NAME=KEY=VALUE,...`` overrides fields of the segmentation's PanelConfig.
"""

from __future__ import annotations

import argparse
import collections
import time
from dataclasses import replace

import numpy as np

from dme.data.synthetic import SyntheticConfig, generate
from dme.segmentation.candidates import candidate_iou, generate_candidates
from index_builder import scene_path

SHOWN = ("door", "drawer", "sliding door", "window", "handle", "knob", "switch", "tap", "mixer")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--artifact", default="artifacts/default")
    ap.add_argument("--objects", type=int, default=60)
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--min-points", type=int, default=150)
    ap.add_argument("--variant", action="append", default=[], help="NAME=KEY=VALUE,... (PanelConfig fields)")
    args = ap.parse_args()
    seg = replace(scene_path.load_scene_artifact(args.artifact).segments.segmentation, threads=2)
    variants = {"served": seg}
    for v in args.variant:
        name, _, spec = v.partition("=")
        fields = {k: float(x) for k, x in (kv.split("=") for kv in spec.split(",") if kv)}
        variants[name] = replace(seg, panel=replace(seg.panel, **fields))
    ds = generate(SyntheticConfig(n_objects=args.objects, world="household", seed=args.seed))
    category = {(p.object_id, p.part_name): p.part.category for p in ds.pairs if p.part is not None}
    print(f"household world: {len(ds.scenes)} views (seed {args.seed}), parts with ≥ {args.min_points} points")
    for name, cfg in variants.items():
        hits: dict[str, list[int]] = collections.defaultdict(lambda: [0, 0])
        counts, secs = [], []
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
        n, k = np.array(list(hits.values())).sum(axis=0)
        shown = " ".join(f"{c} {hits[c][1]}/{hits[c][0]}" for c in SHOWN if c in hits)
        print(f"{name}: recall {k}/{n} = {100 * k / n:.1f} % | {shown} | median {np.median(counts):.0f} candidates, "
              f"{1000 * np.median(secs):.0f} ms per view", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
