"""Ranking accuracy on a labelled scene set for segment databases built several ways from one training world.

The training world is segmented once per segmentation setting (panels off or on); each ranking setting (language
bow | minilm | both, size term off or on) builds its database from those segmentations; every chosen candidate is
scored against the instructed part (IoU ≥ 0.5). Runs on the val split only: the test split is for reporting.

    python benchmarks/ranking_ablation.py --world household --panels --every 3
    python benchmarks/ranking_ablation.py --world synthetic --every 3
"""

from __future__ import annotations

import argparse
import collections
import time
from dataclasses import replace

from dme.data import load_dataset
from dme.data.scene_set import load_scene_set
from dme.language import tokenize
from dme.segmentation.candidates import SegmentationConfig, candidate_iou, generate_candidates
from dme.segmentation.ranking_config import RankingConfig
from dme.segmentation.scenes import segment_scenes
from dme.segmentation.scoring import choose_parts_for_manual
from dme.segmentation.training_segments import build_segment_database


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--world", default="household", help="training dataset: household | synthetic")
    ap.add_argument("--panels", action="store_true", help="panel candidates in training and test segmentation")
    ap.add_argument("--scenes", default=".cache/dme/scene-bench")
    ap.add_argument("--every", type=int, default=1, help="every n-th val scene")
    ap.add_argument("--languages", default="bow,minilm,both")
    ap.add_argument("--size-sigmas", default="0,0.5")
    args = ap.parse_args()
    seg = replace(SegmentationConfig(), panels=args.panels)
    t0 = time.time()
    ds = load_dataset(args.world)
    segs = segment_scenes(ds, sorted(ds.folds), seg, progress=False)
    print(f"{args.world}: training scenes segmented in {time.time() - t0:.0f} s", flush=True)
    scenes = load_scene_set(args.scenes, split="val")[:: args.every]
    cands = {
        s.id: generate_candidates(s.points, s.sensor_origin, replace(seg, max_points=len(s.points))).candidates
        for s in scenes
    }
    for lang in args.languages.split(","):
        for sigma in (float(v) for v in args.size_sigmas.split(",")):
            rc = RankingConfig(language=lang, size_sigma=sigma)
            db = build_segment_database(ds, set(ds.folds), rc, seg, segmentations=segs, progress=False)
            hits: collections.Counter[str] = collections.Counter()
            tot: collections.Counter[str] = collections.Counter()
            for s in scenes:
                cs = cands[s.id]
                picks = choose_parts_for_manual(
                    s.points, cs, [tokenize(i.text) for i in s.instructions], db, s.sensor_origin
                )
                for ins, (ci, _) in zip(s.instructions, picks, strict=True):
                    tot[s.object] += 1
                    hits[s.object] += bool(cs) and candidate_iou(cs[ci].indices, s.mask(ins.part_label)) >= 0.5
            per = " ".join(f"{k} {hits[k]}/{tot[k]}" for k in sorted(tot))
            overall = sum(hits.values()) / max(1, sum(tot.values()))
            print(f"{args.world} panels={args.panels} language={lang} size_sigma={sigma}: {per}; {overall:.1%}")


if __name__ == "__main__":
    main()
