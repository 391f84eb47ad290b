"""The scene path of an artifact evaluated on a labelled scene set (``dme evaluate-scenes``).

    dme evaluate-scenes --artifact artifacts/default --scenes .cache/dme/scene-bench --split all --out runs/scene-eval

Every scene runs what the service's scene route runs, in process (:mod:`index_builder.scene_path`): segmentation
→ ranking of the candidates for all of the scene's instructions → per instruction the chosen candidate's
part-frame inputs → embedding + FAISS search → the top trajectory (15 waypoints) mapped into the scene with the
candidate's frame. Per instruction it scores:

* candidate recall: the best candidate's IoU with the instructed part (on the scene's point indices) ≥ 0.5;
* ranking accuracy: the chosen candidate's IoU ≥ 0.5;
* reach: the scene-frame trajectory's polyline passes within 3 cm of the true part's points (cKDTree of the
  part's points queried at points every 2 mm along the polyline);
* motion fit: :func:`dme.motion.motion_kind` of that trajectory on the chosen part frame equals the instruction's
  ``motion``;

and per scene the latency of segmentation, ranking and retrieval (inputs, embedding and search of all its
instructions) and the number of candidates. Writes ``report.json``, ``table.md`` and one PNG per scene to the
output directory (:func:`write_outputs`). Run the tests: ``pytest tests/index_builder/test_evaluate_scenes.py``.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from dme.data.scene_set import LabelledScene
from dme.data.types import Trajectory
from dme.evaluation.fusion import FUSION_LANGUAGES
from dme.motion import motion_kind
from dme.trajectory import transform
from index_builder import scene_path
from index_builder.artifact import Artifact

IOU_OK = 0.5
REACH_M = 0.03
SAMPLE_STEP_M = 0.002
UP = (0.0, 0.0, 1.0)  # scene sets are in a z-up world frame
METRICS = ("candidate_recall", "ranking_accuracy", "reach", "motion_fit")
SHORT = ("cand", "rank", "reach", "motion")  # PNG panel titles
TIMINGS = ("segmentation_ms", "ranking_ms", "retrieval_ms", "total_ms")
NO_FUSION = {"lang_fusion": 0.0, "fusion_language": "bow"}  # the retrieval of reports written without the setting


def iou(indices: np.ndarray, mask: np.ndarray) -> float:
    """IoU of a set of point indices with a boolean mask over the same cloud."""
    idx = np.unique(np.asarray(indices, np.int64))
    if idx.size and (idx.min() < 0 or idx.max() >= len(mask)):
        raise ValueError(f"iou: indices outside 0..{len(mask) - 1}")
    inter = int(np.count_nonzero(mask[idx]))
    union = int(idx.size + np.count_nonzero(mask) - inter)
    return inter / union if union else 0.0


def polyline_samples(positions: np.ndarray, step: float = SAMPLE_STEP_M) -> np.ndarray:
    """Points every ``step`` metres (or closer) along the polyline through ``positions`` (ends included)."""
    P = np.asarray(positions, np.float64).reshape(-1, 3)
    out = [P[:1]]
    for a, b in itertools.pairwise(P):
        n = max(1, math.ceil(float(np.linalg.norm(b - a)) / step))
        out.append(a + (b - a) * (np.arange(1, n + 1)[:, None] / n))
    return np.concatenate(out)


def reach_distance(positions: np.ndarray, part_points: np.ndarray, step: float = SAMPLE_STEP_M) -> float:
    """The closest approach (m) of the polyline through ``positions`` to ``part_points`` (within ``step`` / 2)."""
    pts = np.asarray(part_points, np.float64).reshape(-1, 3)
    if len(pts) == 0:
        return math.inf
    d, _ = cKDTree(pts).query(polyline_samples(positions, step), k=1)
    return float(np.min(d))


def _ms(t0: float) -> float:
    return round((time.perf_counter() - t0) * 1e3, 3)


def evaluate_scene(
    artifact: Artifact,
    scene: LabelledScene,
    threads: int = 1,
    lang_fusion: float = 0.0,
    fusion_language: str = "bow",
    motion_intent: float = 0.0,
    fit_grasp: bool = False,
) -> tuple[dict[str, Any], dict[int, np.ndarray]]:
    """The scene path on one labelled scene: its record with one entry per instruction (see the module
    docstring), and the point indices of the chosen candidates (for :func:`scene_png`); ``lang_fusion``,
    ``fusion_language``, ``motion_intent``: the retrieval's language fusion and motion-intent term
    (:mod:`index_builder.language_fusion`, :mod:`index_builder.motion_intent`; 0 = off); ``fit_grasp``: the
    trajectory fitted to the segment before it is scored (:mod:`dme.geometry.grasp_fit`, as ``DME_FIT_GRASP``)."""
    from dme.geometry.grasp_fit import GraspFitConfig

    fit = GraspFitConfig() if fit_grasp else None
    points, origin = scene.points, np.asarray(scene.sensor_origin, np.float64)
    t_all = time.perf_counter()
    t0 = time.perf_counter()
    cands = scene_path.segment(points, origin, threads=threads, artifact=artifact)
    seg_ms = _ms(t0)
    texts = [ins.text for ins in scene.instructions]
    t0 = time.perf_counter()
    choices = scene_path.choose(artifact, cands, points, origin, texts) if cands else [(None, 0.0)] * len(texts)
    rank_ms = _ms(t0)
    lib = artifact.library
    steps: list[dict[str, Any]] = []
    retrieval_ms = 0.0
    for ins, (cand, score) in zip(scene.instructions, choices, strict=True):
        mask = scene.mask(ins.part_label)
        ious = [iou(c.indices, mask) for c in cands]
        best = int(np.argmax(ious)) if ious else -1
        step: dict[str, Any] = {
            "scene": scene.id,
            "object": scene.object,
            "split": scene.split,
            "text": ins.text,
            "target_part": {"label": ins.part_label, "name": scene.part(ins.part_label).name},
            "target_points": int(np.count_nonzero(mask)),
            "best_candidate": best,
            "best_iou": round(ious[best], 4) if ious else 0.0,
            "chosen_candidate": None,
            "chosen_iou": 0.0,
            "chosen_score": None,
            "chosen_frame": None,
            "reach_m": None,
            "motion_expected": ins.motion,
            "motion_predicted": None,
            "retrieved": None,
            "trajectory_scene": None,
            "grasp_fit": None,
        }
        if cand is not None:
            t0 = time.perf_counter()
            part_pts, others, origin_part = scene_path.part_frame_inputs(cand, points, origin)
            scores, ids = scene_path.retrieve_numpy(
                artifact, part_pts, ins.text, 1, others, origin_part, lang_fusion, fusion_language, motion_intent
            )
            retrieval_ms += _ms(t0)
            row = lib.row_of[int(ids[0])]
            entry = lib.entries[row]
            traj_part, fitted = scene_path.fitted_trajectory(artifact, row, cand, points, cand.frame, fit)
            traj = transform(traj_part, cand.frame)
            ci = scene_path.candidate_index(cands, cand)
            step.update(
                chosen_candidate=ci,
                chosen_iou=round(ious[ci], 4),
                chosen_score=round(float(score), 6),
                chosen_frame=np.asarray(cand.frame, float).round(6).tolist(),  # T_scene_part
                reach_m=round(reach_distance(traj.positions, points[mask]), 5),
                motion_predicted=motion_kind(traj, cand.frame, UP),
                retrieved={
                    "id": int(ids[0]),
                    "score": round(float(scores[0]), 6),
                    "demo_id": entry.demo_id,
                    "object_id": entry.object_id,
                    "part_name": entry.part_name,
                    "instruction": entry.instruction,
                },
                trajectory_scene=traj.to_dicts(),
                grasp_fit=fitted.to_json() if fit is not None else None,
            )
        step.update(instruction_metrics(step))
        steps.append(step)
    record = {
        "scene": scene.id,
        "object": scene.object,
        "split": scene.split,
        "n_points": len(points),
        "n_candidates": len(cands),
        "timings": {
            "segmentation_ms": seg_ms,
            "ranking_ms": rank_ms,
            "retrieval_ms": round(retrieval_ms, 3),
            "total_ms": _ms(t_all),
        },
        "instructions": steps,
    }
    chosen = {
        s["chosen_candidate"]: cands[s["chosen_candidate"]].indices for s in steps if s["chosen_candidate"] is not None
    }
    return record, chosen


def instruction_metrics(step: dict[str, Any]) -> dict[str, bool]:
    """The four per-instruction outcomes of an instruction record."""
    reach = step["reach_m"]
    return {
        "candidate_recall": step["best_iou"] >= IOU_OK,
        "ranking_accuracy": step["chosen_iou"] >= IOU_OK,
        "reach": reach is not None and reach <= REACH_M,
        "motion_fit": step["motion_predicted"] == step["motion_expected"],
    }


def aggregate(scenes: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Rates of the four metrics over the instructions of ``scenes``, mean timings and candidates per scene."""
    steps = [s for sc in scenes for s in sc["instructions"]]
    out: dict[str, Any] = {"scenes": len(scenes), "instructions": len(steps)}
    for m in METRICS:
        out[m] = round(float(np.mean([s[m] for s in steps])), 4) if steps else None
    for t in TIMINGS:
        out[t] = round(float(np.mean([sc["timings"][t] for sc in scenes])), 2) if scenes else None
    out["candidates_per_scene"] = round(float(np.mean([sc["n_candidates"] for sc in scenes])), 2) if scenes else None
    return out


def summarise(scenes: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Aggregates overall, per split and per object."""
    by = {
        key: {v: aggregate([s for s in scenes if s[key] == v]) for v in sorted({s[key] for s in scenes})}
        for key in ("split", "object")
    }
    confusion: dict[str, dict[str, int]] = {}
    for s in (s for sc in scenes for s in sc["instructions"]):
        row = confusion.setdefault(s["motion_expected"], {})
        key = str(s["motion_predicted"])
        row[key] = row.get(key, 0) + 1
    return {
        "overall": aggregate(scenes),
        "per_split": by["split"],
        "per_object": by["object"],
        "motion_confusion": confusion,  # expected → predicted → instructions
    }


def merge_reports(reports: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """One report of the scenes of several runs (e.g. one per split) of the same artifact; the summary is
    recomputed from the scene records."""
    if not reports:
        raise ValueError("merge_reports: no reports")
    versions = {r["artifact"]["version"] for r in reports}
    if len(versions) != 1:
        raise ValueError(f"merge_reports: reports of different artifacts {sorted(versions)}")
    retrievals = {json.dumps({"fit_grasp": False, **r.get("retrieval", NO_FUSION)}, sort_keys=True) for r in reports}
    if len(retrievals) != 1:
        raise ValueError(f"merge_reports: reports of different retrieval settings {sorted(retrievals)}")
    records = [sc for r in reports for sc in r["scenes"]]
    ids = [sc["scene"] for sc in records]
    dup = sorted({i for i in ids if ids.count(i) > 1})
    if dup:
        raise ValueError(f"merge_reports: scene {dup[0]!r} is in more than one report")
    return {
        "artifact": reports[0]["artifact"],
        "retrieval": reports[0].get("retrieval", NO_FUSION),
        "thresholds": reports[0]["thresholds"],
        "summary": summarise(records),
        "scenes": records,
        "merged_from": [r.get("scene_set") for r in reports],
    }


def evaluate_scene_set(
    artifact: Artifact,
    scenes: Sequence[LabelledScene],
    threads: int = 1,
    on_scene: Callable[[int, int, dict[str, Any]], None] | None = None,
    png_dir: Path | None = None,
    lang_fusion: float = 0.0,
    fusion_language: str = "bow",
    motion_intent: float = 0.0,
    fit_grasp: bool = False,
) -> dict[str, Any]:
    """Evaluate every scene (a PNG per scene in ``png_dir`` when given); ``on_scene(i, n, record)`` after each."""
    records = []
    for i, scene in enumerate(scenes):
        rec, chosen = evaluate_scene(artifact, scene, threads, lang_fusion, fusion_language, motion_intent, fit_grasp)
        if png_dir is not None:
            scene_png(scene, rec, chosen, png_dir / f"{scene.id}.png")
        records.append(rec)
        if on_scene is not None:
            on_scene(i, len(scenes), rec)
    return {
        "artifact": {"path": str(artifact.path), "version": artifact.version},
        "retrieval": {
            "lang_fusion": float(lang_fusion),
            "fusion_language": fusion_language,
            "motion_intent": float(motion_intent),
            "fit_grasp": bool(fit_grasp),
        },
        "thresholds": {"iou": IOU_OK, "reach_m": REACH_M},
        "summary": summarise(records),
        "scenes": records,
    }


# ---- outputs ---------------------------------------------------------------------------------------------


def _pct(v: float | None) -> str:
    return "—" if v is None else f"{100 * v:.1f}"


def table_markdown(summary: dict[str, Any]) -> str:
    """The per-object and overall table (rates in %, latencies in ms)."""
    head = (
        "| group | scenes | instr. | cand. recall % | ranking acc. % | reach % | motion fit % | cands/scene "
        "| seg ms | rank ms | retr. ms | total ms |\n" + "|" + "---|" * 12 + "\n"
    )

    def row(name: str, a: dict[str, Any]) -> str:
        cells = [name, str(a["scenes"]), str(a["instructions"])] + [_pct(a[m]) for m in METRICS]
        cells += [f"{a['candidates_per_scene']:.1f}"] + [f"{a[t]:.0f}" for t in TIMINGS]
        return "| " + " | ".join(cells) + " |\n"

    body = "".join(row(o, a) for o, a in summary["per_object"].items())
    body += "".join(row(f"split {s}", a) for s, a in summary["per_split"].items())
    return head + body + row("**overall**", summary["overall"])


def _view(points: np.ndarray, origin: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
    """A pinhole projection from the sensor towards the cloud's centroid: scene points → 2-D image coords."""
    fwd = points.mean(axis=0) - origin
    fwd = fwd / max(float(np.linalg.norm(fwd)), 1e-9)
    right = np.cross(fwd, np.array(UP))
    if np.linalg.norm(right) < 1e-6:
        right = np.cross(fwd, [0.0, 1.0, 0.0])
    right /= np.linalg.norm(right)
    cam_up = np.cross(right, fwd)

    def project(p: np.ndarray) -> np.ndarray:
        q = np.asarray(p, np.float64).reshape(-1, 3) - origin
        depth = np.maximum(q @ fwd, 1e-3)
        return np.stack([(q @ right) / depth, (q @ cam_up) / depth], axis=1)

    return project


def scene_png(scene: LabelledScene, record: dict[str, Any], cands_indices: dict[int, np.ndarray], path: Path) -> None:
    """One panel per instruction: the cloud seen from the sensor, the true part (green), the chosen segment
    (orange) and the returned trajectory (line; dots coloured by gripper state)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = record["instructions"]
    n = max(1, len(steps))
    cols = min(n, 3)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 4.4 * rows), squeeze=False)
    project = _view(scene.points, np.asarray(scene.sensor_origin, np.float64))
    uv = project(scene.points)
    rng = np.random.default_rng(0)
    show = rng.choice(len(uv), size=min(len(uv), 15000), replace=False)
    grip_colors = np.array(["tab:blue", "tab:red", "tab:purple"])  # open, closed, holding
    for ax, step in zip(axes.ravel(), steps, strict=False):
        ax.scatter(uv[show, 0], uv[show, 1], s=0.3, c="0.75", linewidths=0)
        mask = scene.mask(step["target_part"]["label"])
        ax.scatter(uv[mask, 0], uv[mask, 1], s=1.0, c="tab:green", linewidths=0, label="true part")
        ci = step["chosen_candidate"]
        if ci is not None:
            idx = cands_indices[ci]
            ax.scatter(uv[idx, 0], uv[idx, 1], s=1.0, c="tab:orange", alpha=0.6, linewidths=0, label="chosen")
        if step["trajectory_scene"]:
            traj = Trajectory.from_waypoints(step["trajectory_scene"])
            w = project(traj.positions)
            ax.plot(w[:, 0], w[:, 1], "-", c="k", lw=1.0)
            ax.scatter(w[:, 0], w[:, 1], s=10, c=grip_colors[traj.gripper], zorder=3)
        ok = " ".join(f"{short}{'✓' if step[k] else '✗'}" for short, k in zip(SHORT, METRICS, strict=True))
        reach = "—" if step["reach_m"] is None else f"{100 * step['reach_m']:.1f} cm"
        ax.set_title(
            f"{step['text'][:48]}\nIoU {step['chosen_iou']:.2f} (best {step['best_iou']:.2f}), reach {reach}\n"
            f"motion {step['motion_predicted']} (expected {step['motion_expected']})\n{ok}",
            fontsize=7,
        )
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
    for ax in axes.ravel()[len(steps) :]:
        ax.axis("off")
    axes[0, 0].legend(loc="lower left", fontsize=6, markerscale=6)
    fig.suptitle(
        f"{scene.id} ({scene.object}, {scene.split}): {record['n_candidates']} candidates; "
        "trajectory waypoints blue = open, red = closed, purple = holding",
        fontsize=9,
    )
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_outputs(report: dict[str, Any], out: Path) -> dict[str, Path]:
    """``report.json`` and ``table.md`` in ``out``; returns their paths."""
    out.mkdir(parents=True, exist_ok=True)
    paths = {"report": out / "report.json", "table": out / "table.md"}
    paths["report"].write_text(json.dumps(report, indent=1))
    paths["table"].write_text(table_markdown(report["summary"]))
    return paths


# ---- command line ----------------------------------------------------------------------------------------


def progress_line(i: int, n: int, rec: dict[str, Any]) -> str:
    steps = rec["instructions"]
    ok = {m: sum(s[m] for s in steps) for m in METRICS}
    t = rec["timings"]
    return (
        f"[{i + 1}/{n}] {rec['scene']}: {rec['n_candidates']} candidates, {len(steps)} instr.: "
        + ", ".join(f"{m} {ok[m]}/{len(steps)}" for m in METRICS)
        + f"; seg {t['segmentation_ms']:.0f} ms, rank {t['ranking_ms']:.0f} ms, retr {t['retrieval_ms']:.0f} ms"
    )


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="dme evaluate-scenes",
        description="Run an artifact's scene path (segmentation → ranking → retrieval) on a labelled scene set "
        "and report candidate recall, ranking accuracy, reach, motion fit and latency per instruction and object.",
    )
    p.add_argument("--artifact", default="artifacts/default", help="artifact directory (default artifacts/default)")
    p.add_argument("--scenes", default=".cache/dme/scene-bench", help="scene set directory (with scenes.json)")
    p.add_argument("--split", choices=("val", "test", "all"), default="all", help="scenes of this split (default all)")
    p.add_argument("--objects", default=None, help="only the scenes of these objects (comma-separated)")
    p.add_argument("--limit", type=int, default=None, help="only the first N scenes")
    p.add_argument("--out", default="runs/scene-eval", help="output directory (report.json, table.md, PNGs)")
    p.add_argument("--no-png", action="store_true", help="skip the per-scene PNGs")
    p.add_argument(
        "--threads", type=int, default=1,
        help="segmentation threads (default 1; the service uses every usable CPU, DME_SEGMENTATION_THREADS)",
    )  # fmt: skip
    p.add_argument(
        "--lang-fusion", type=float, default=0.0,
        help="retrieval: fuse the similarities with the language similarity to each library instruction, this "
        "weight (index_builder.language_fusion; default 0 = off, the paper's retrieval)",
    )  # fmt: skip
    p.add_argument(
        "--fusion-language", choices=FUSION_LANGUAGES, default="bow", help="--lang-fusion's similarity (default bow)"
    )
    p.add_argument(
        "--motion-intent", type=float, default=0.0,
        help="retrieval: add this weight times log P(the trajectory's motion kind | the instruction), learned from "
        "the library (index_builder.motion_intent; default 0 = off, as DME_MOTION_INTENT)",
    )  # fmt: skip
    p.add_argument(
        "--fit-grasp", action="store_true",
        help="fit each retrieved trajectory to the chosen segment before scoring it: a turn about the part's axis, "
        "its grasp lowered onto the part (dme.geometry.grasp_fit; off by default; the served default: DME_FIT_GRASP)",
    )  # fmt: skip
    p.add_argument("--model-loader", default=None, help="module:function loading the checkpoint (tests)")
    p.add_argument(
        "--merge",
        nargs="+",
        metavar="RUN",
        default=None,
        help="instead of evaluating: merge the report.json (and PNGs) of these output directories into --out",
    )
    return p


def merge_main(runs: Sequence[str], out: Path) -> int:
    import shutil

    reports = []
    for run in runs:
        path = Path(run) / "report.json"
        if not path.is_file():
            raise SystemExit(f"{path}: no report.json (an output directory of dme evaluate-scenes expected)")
        reports.append(json.loads(path.read_text()))
    try:
        report = merge_reports(reports)
    except ValueError as exc:
        raise SystemExit(str(exc)) from None
    out.mkdir(parents=True, exist_ok=True)
    for run in runs:
        for png in Path(run).glob("*.png"):
            if png.parent.resolve() != out.resolve():
                shutil.copy2(png, out / png.name)
    paths = write_outputs(report, out)
    print(table_markdown(report["summary"]))
    print(f"merged {len(runs)} runs ({len(report['scenes'])} scenes) into {paths['report']}, {paths['table']}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.merge:
        return merge_main(args.merge, Path(args.out))
    from dme.data.scene_set import load_scene_set

    if args.limit is not None and args.limit < 1:
        raise SystemExit(f"--limit must be at least 1, got {args.limit}")
    if not args.lang_fusion >= 0:
        raise SystemExit(f"--lang-fusion must be a weight >= 0, got {args.lang_fusion}")
    if not args.motion_intent >= 0:
        raise SystemExit(f"--motion-intent must be a weight >= 0, got {args.motion_intent}")
    scenes = load_scene_set(args.scenes, None if args.split == "all" else args.split)
    if args.objects:
        wanted = {o.strip() for o in args.objects.split(",") if o.strip()}
        unknown = wanted - {s.object for s in scenes}
        if unknown:
            raise SystemExit(f"--objects: no scenes of {sorted(unknown)} in {args.scenes} (split {args.split})")
        scenes = [s for s in scenes if s.object in wanted]
    if args.limit is not None:
        scenes = scenes[: args.limit]
    if not scenes:
        raise SystemExit(f"{args.scenes}: no scenes of split {args.split!r}")
    artifact = scene_path.load_scene_artifact(args.artifact, args.model_loader)
    out = Path(args.out)
    print(f"evaluate-scenes: {len(scenes)} scenes of {args.scenes} (split {args.split}), artifact {artifact.version}")
    report = evaluate_scene_set(
        artifact,
        scenes,
        threads=args.threads,
        on_scene=lambda i, n, rec: print(progress_line(i, n, rec), flush=True),
        png_dir=None if args.no_png else out,
        lang_fusion=args.lang_fusion,
        fusion_language=args.fusion_language,
        motion_intent=args.motion_intent,
        fit_grasp=args.fit_grasp,
    )
    report["scene_set"] = {"path": str(args.scenes), "split": args.split, "objects": args.objects, "limit": args.limit}
    paths = write_outputs(report, out)
    print(table_markdown(report["summary"]))
    print(f"wrote {paths['report']}, {paths['table']}" + ("" if args.no_png else f" and {len(scenes)} PNGs"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
