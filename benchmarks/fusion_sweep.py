"""Language fusion of the scene path's retrieval, swept over weights, languages and motion-intent weights on a
scene-benchmark split.

    python benchmarks/fusion_sweep.py --split val --out runs/fusion-sweep        # ~2 min on the 2-core box
    python benchmarks/fusion_sweep.py --split val --reword synonym --out runs/fusion-sweep-synonym
    python benchmarks/fusion_sweep.py --split val --motion-intents 0,1,2,4 --out runs/fusion-sweep-intent

Each scene is segmented and ranked once (the choice does not depend on the fusion); per instruction the chosen
part's DME similarities over the whole library are fused with the language similarity to every library
instruction (:func:`index_builder.language_fusion.fuse_retrieved`) at each weight, and the top trajectory is scored
for reach and motion fit exactly as ``dme evaluate-scenes --lang-fusion W --fusion-language L`` scores it (the
same functions); ``--motion-intents`` adds the motion-intent term at each of those weights
(:mod:`index_builder.motion_intent`, ``dme evaluate-scenes --motion-intent V``). Prints a table, writes
``sweep.json`` and ``sweep.png`` (reach and motion fit against the weight, a panel per motion-intent weight).
``--reword KIND`` rewords every instruction first (:func:`dme.data.paraphrase.reword`, seed ``--reword-seed``; the
ranking sees the reworded text too, so its accuracy may change). Choose on ``--split val``; the test split is for
reporting the chosen setting.
"""

from __future__ import annotations

import argparse
import itertools
import json
import time
from pathlib import Path

import numpy as np

from dme.data.paraphrase import KINDS, reword
from dme.data.scene_set import load_scene_set
from dme.evaluation.fusion import FUSION_LANGUAGES
from dme.language import tokenize
from dme.motion import motion_kind
from dme.trajectory import transform
from index_builder import scene_path
from index_builder.evaluate_scenes import REACH_M, UP, iou, reach_distance
from index_builder.language_fusion import fuse_retrieved, fusion_k

WEIGHTS = (0.0, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--artifact", default="artifacts/default")
    ap.add_argument("--scenes", default=".cache/dme/scene-bench")
    ap.add_argument("--split", default="val", choices=("val", "test", "all"))
    ap.add_argument("--languages", default="bow,minilm", help=f"comma-separated, of {FUSION_LANGUAGES}")
    ap.add_argument("--threads", type=int, default=2, help="segmentation threads")
    ap.add_argument("--reword", choices=KINDS, default=None, help="reword every instruction this way first")
    ap.add_argument("--reword-seed", type=int, default=0)
    ap.add_argument("--weights", default=",".join(f"{w:g}" for w in WEIGHTS), help="fusion weights, comma-separated")
    ap.add_argument("--motion-intents", default="0", help="motion-intent weights, comma-separated (default 0)")
    ap.add_argument("--out", default="runs/fusion-sweep")
    args = ap.parse_args()
    languages = [x for x in args.languages.split(",") if x]
    weights = [float(x) for x in args.weights.split(",") if x]
    intents = [float(x) for x in args.motion_intents.split(",") if x]
    art = scene_path.load_scene_artifact(args.artifact)
    lib = art.library
    scenes = load_scene_set(args.scenes, None if args.split == "all" else args.split)
    known = sorted({w for e in lib.entries for w in tokenize(e.instruction or "")})  # for unseen_word

    def text_of(text: str) -> str:
        return text if args.reword is None else reword(text, args.reword, args.reword_seed, known)

    # per instruction: (record, scores and ids over the whole library, chosen frame, true part points)
    steps = []
    t0 = time.perf_counter()
    for n, s in enumerate(scenes):
        pts, origin = s.points, np.asarray(s.sensor_origin, np.float64)
        cands = scene_path.segment(pts, origin, threads=args.threads, artifact=art)
        texts = [text_of(i.text) for i in s.instructions]
        choices = scene_path.choose(art, cands, pts, origin, texts, args.threads) if cands else []
        for ins, text, (cand, _) in zip(s.instructions, texts, choices, strict=False):
            part_pts, others, origin_part = scene_path.part_frame_inputs(cand, pts, origin)
            scores, ids = scene_path.retrieve_numpy(art, part_pts, text, fusion_k(art), others, origin_part)
            mask = s.mask(ins.part_label)
            steps.append((ins, text, scores, ids, np.asarray(cand.frame), pts[mask], iou(cand.indices, mask) >= 0.5))
        print(
            f"[{n + 1}/{len(scenes)}] {s.id}: {len(texts)} instructions ({time.perf_counter() - t0:.0f} s)", flush=True
        )
    n_all = sum(len(s.instructions) for s in scenes)  # instructions without a candidate count as failures
    outcome: dict[tuple[int, int], tuple[bool, bool]] = {}

    def score(k: int, row: int) -> tuple[bool, bool]:
        if (k, row) not in outcome:
            ins, _, _, _, frame, part, _ = steps[k]
            traj = transform(lib.normalized_trajectory(row), frame)
            outcome[(k, row)] = (
                reach_distance(traj.positions, part) <= REACH_M,
                motion_kind(traj, frame, UP) == ins.motion,
            )
        return outcome[(k, row)]

    rows = []
    for lang, v, w in itertools.product(languages, intents, weights):
        reach = motion = 0
        picked = set()
        for k, (_, text, scores, ids, *_rest) in enumerate(steps):
            _, top = fuse_retrieved(art, scores, ids, text, w, lang, v)
            row = lib.row_of[int(top[0])]
            picked.add(row)
            r, m = score(k, row)
            reach, motion = reach + r, motion + m
        rows.append(
            {
                "language": lang,
                "weight": w,
                "motion_intent": v,
                "reach": 100 * reach / n_all,
                "motion_fit": 100 * motion / n_all,
                "distinct_trajectories": len(picked),
            }
        )
        r = rows[-1]
        print(f"{lang:6s} w={w:<5g} intent={v:<4g} reach {r['reach']:5.1f} %  motion fit {r['motion_fit']:5.1f} %"
              f"  distinct {len(picked)}", flush=True)  # fmt: skip
    ranking = 100 * sum(st[6] for st in steps) / n_all
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    doc = {"artifact": art.version, "split": args.split, "reword": args.reword, "reword_seed": args.reword_seed,
           "instructions": n_all, "ranking_accuracy": ranking, "rows": rows}  # fmt: skip
    (out / "sweep.json").write_text(json.dumps(doc, indent=1))
    what = f"{args.split} split" + (f", reworded ({args.reword})" if args.reword else "")
    plot(rows, languages, weights, out / "sweep.png", f"{what}, {n_all} instructions (ranking {ranking:.1f} %)")
    print(f"ranking accuracy {ranking:.1f} % (the same for every row); wrote {out / 'sweep.json'}, {out / 'sweep.png'}")


def plot(rows: list[dict], languages: list[str], weights: list[float], path: Path, title: str) -> None:
    """One panel per motion-intent weight: reach and motion fit against the fusion weight, a line per language."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    intents = sorted({row["motion_intent"] for row in rows})
    ncols = min(3, len(intents))
    nrows = -(-len(intents) // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.2 * ncols, 3.4 * nrows), squeeze=False, sharey=True)
    x = np.arange(len(weights))
    for ax in axes.flat[len(intents) :]:
        ax.set_visible(False)
    for ax, v in zip(axes.flat, intents, strict=False):
        for lang, color in zip(languages, ("tab:blue", "tab:orange", "tab:green"), strict=False):
            r = [row for row in rows if row["language"] == lang and row["motion_intent"] == v]
            ax.plot(x, [row["reach"] for row in r], "-o", c=color, label=f"reach, {lang}")
            ax.plot(x, [row["motion_fit"] for row in r], "--s", c=color, label=f"motion fit, {lang}")
        ax.set_xticks(x, [f"{w:g}" for w in weights])
        ax.set_xlabel("language-fusion weight")
        ax.set_title(f"motion intent {v:g}", fontsize=9)
        ax.grid(alpha=0.3)
    for row_axes in axes:
        row_axes[0].set_ylabel("% of instructions")
    axes[0][0].legend(fontsize=7)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    main()
