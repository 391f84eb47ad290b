"""Candidate recall of the segmentation on a labelled scene set: for every instructed part, the best candidate's
IoU with it (recall = share with IoU ≥ 0.5), per object and part, with and without panel candidates.

    python benchmarks/candidate_recall.py --split val --every 2
"""

from __future__ import annotations

import argparse
import collections
import time
from dataclasses import replace

import numpy as np

from dme.data.scene_set import load_scene_set
from dme.segmentation.candidates import SegmentationConfig, candidate_iou, generate_candidates


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenes", default=".cache/dme/scene-bench")
    ap.add_argument("--split", default="val", choices=("val", "test", "all"))
    ap.add_argument("--every", type=int, default=1, help="every n-th scene")
    args = ap.parse_args()
    scenes = load_scene_set(args.scenes, split=None if args.split == "all" else args.split)[:: args.every]
    for name, cfg in (("default", SegmentationConfig()), ("panels", replace(SegmentationConfig(), panels=True))):
        best: dict[tuple[str, str], list[float]] = collections.defaultdict(list)
        counts, secs = [], []
        for s in scenes:
            t0 = time.perf_counter()
            cands = generate_candidates(s.points, s.sensor_origin, replace(cfg, max_points=len(s.points))).candidates
            secs.append(time.perf_counter() - t0)
            counts.append(len(cands))
            for label in sorted({i.part_label for i in s.instructions}):
                m = s.mask(label)
                best[(s.object, s.part(label).name)].append(
                    max((candidate_iou(c.indices, m) for c in cands), default=0)
                )
        for (obj, part), v in sorted(best.items()):
            print(f"{name}: {obj}/{part}: recall {np.mean(np.array(v) >= 0.5):.0%}, mean best IoU {np.mean(v):.2f}")
        allv = np.concatenate([np.asarray(v) for v in best.values()])
        print(f"{name}: overall recall {np.mean(allv >= 0.5):.1%} over {allv.size} scene parts; "
              f"median {np.median(counts):.0f} candidates, {np.median(secs):.2f} s per scene")  # fmt: skip


if __name__ == "__main__":
    main()
