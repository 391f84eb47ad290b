"""Rows of planners over many simulated episodes: records, a success table with Wilson intervals, roll-out strips.

:func:`evaluate` draws ``episodes`` episodes per object (round robin over the objects, seeded), and runs every row
(a name and a planner, see :mod:`dme.sim.episode`) on each from the same initial state; :func:`write_outputs`
writes ``report.json`` (every record), ``table.md`` (success rate and Wilson 95 % interval per row, per row and
part kind, and the failure stages) and one ``rollout-<part kind>.png`` per part kind (matplotlib: the view's
points seen from the sensor side, the instructed part highlighted, each row's planned waypoints and executed
gripper path). ``dme sim-eval`` (``index_builder/sim_eval.py``) adds the artifact's rows.

Run the tests: ``pytest tests/sim/test_evaluate.py``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from dme.data.types import Trajectory
from dme.sim.episode import STAGES, Plan, SceneBuilder, SimScene, draw_episode, run
from dme.sim.executor import execute

Planner = Callable[[SimScene], Plan]


def wilson(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion (95 % for z = 1.96); (0, 1) for n = 0."""
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    d = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / d
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return max(0.0, centre - half), min(1.0, centre + half)


def evaluate(
    builder: SceneBuilder,
    objects: Sequence[str],
    rows: Sequence[tuple[str, Planner]],
    episodes: int,
    seed: int = 0,
    log: Callable[[str], None] = print,
    free_base: bool = False,
) -> list[dict[str, Any]]:
    """``episodes`` episodes in all (object ``i % len(objects)`` for episode ``i``), every row on each."""
    if episodes < 1 or not objects or not rows:
        raise ValueError("evaluate: need episodes >= 1, at least one object and one row")
    records: list[dict[str, Any]] = []
    for i in range(episodes):
        name = objects[i % len(objects)]
        t0 = time.perf_counter()
        ep = draw_episode(builder, name, i // len(objects), seed)
        sim = SimScene(builder, ep, free_base)
        outcome = []
        for row, planner in rows:
            rec = run(sim, planner, row=row)
            records.append(rec)
            outcome.append(f"{row} {'ok' if rec['success'] else rec['failure_stage']} ({rec['joint_delta']:+.3f})")
        log(f"[{i + 1}/{episodes}] {ep.id} {ep.part} {ep.action} {ep.text!r}: {'; '.join(outcome)} "
            f"({time.perf_counter() - t0:.1f} s)")  # fmt: skip
    return records


def summary(records: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Success counts, rates and Wilson intervals per row, per (row, part kind), and failure stages per row."""

    def cell(rs: list[dict[str, Any]]) -> dict[str, Any]:
        k = sum(bool(r["success"]) for r in rs)
        lo, hi = wilson(k, len(rs))
        return {
            "n": len(rs),
            "success": k,
            "rate": round(k / len(rs), 4) if rs else None,
            "wilson95": [round(lo, 4), round(hi, 4)],
        }

    rows = list(dict.fromkeys(r["row"] for r in records))
    kinds = sorted({r["part_kind"] for r in records})
    out: dict[str, Any] = {"rows": {}, "by_part_kind": {}, "failure_stages": {}, "wall_s_per_episode": {}}
    for row in rows:
        mine = [r for r in records if r["row"] == row]
        out["rows"][row] = cell(mine)
        out["by_part_kind"][row] = {k: cell([r for r in mine if r["part_kind"] == k]) for k in kinds}
        out["failure_stages"][row] = {s: sum(r["failure_stage"] == s for r in mine) for s in STAGES}
        out["wall_s_per_episode"][row] = round(float(np.mean([r["wall_s"] for r in mine])), 3)
    return out


def table_markdown(s: dict[str, Any]) -> str:
    def fmt(c: dict[str, Any]) -> str:
        if not c["n"]:
            return "–"
        return f"{c['success']}/{c['n']} = {c['rate']:.2f} [{c['wilson95'][0]:.2f}, {c['wilson95'][1]:.2f}]"

    rows = list(s["rows"])
    kinds = sorted({k for r in rows for k in s["by_part_kind"][r]})
    lines = ["| row | success (Wilson 95 %) | " + " | ".join(kinds) + " | s / episode |"]
    lines.append("|" + "---|" * (3 + len(kinds)))
    for r in rows:
        cells = [fmt(s["by_part_kind"][r][k]) for k in kinds]
        lines.append(f"| {r} | {fmt(s['rows'][r])} | " + " | ".join(cells) + f" | {s['wall_s_per_episode'][r]:.1f} |")
    lines += ["", "| row | " + " | ".join(STAGES) + " |", "|" + "---|" * (1 + len(STAGES))]
    for r in rows:
        lines.append(f"| {r} | " + " | ".join(str(s["failure_stages"][r][st]) for st in STAGES) + " |")
    return "\n".join(lines) + "\n"


def rollout_png(records: Sequence[dict[str, Any]], builder: SceneBuilder, seed: int, path: Path) -> None:
    """One episode's rows side by side: the view's points (x-z, seen from the front), the instructed part in
    colour, the planned waypoints (dots) and the executed gripper path (line)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ep_id = records[0]["episode"]
    name, index = ep_id.rsplit("-e", 1)
    sim = SimScene(builder, draw_episode(builder, name, int(index), seed))
    view = sim.observe()
    rng = np.random.default_rng(0)
    keep = rng.choice(len(view.points), min(len(view.points), 20000), replace=False)
    pts, lab = view.points[keep], view.labels[keep]
    fig, axes = plt.subplots(1, len(records), figsize=(4.5 * len(records), 4.5), squeeze=False)
    for ax, rec in zip(axes[0], records, strict=True):
        ax.scatter(pts[:, 0], pts[:, 2], s=0.3, c="0.75")
        m = lab == sim.label
        ax.scatter(pts[m, 0], pts[m, 2], s=0.6, c="tab:orange")
        if rec["trajectory"] is not None:
            p = np.asarray(rec["trajectory"]["positions"])
            ax.scatter(p[:, 0], p[:, 2], s=12, c=np.asarray(rec["trajectory"]["gripper"]), cmap="coolwarm", zorder=3)
        if rec["tcp_path"]:
            t = np.asarray(rec["tcp_path"])
            ax.plot(t[:, 0], t[:, 2], "k-", lw=1, zorder=4)
        verdict = "success" if rec["success"] else rec["failure_stage"]
        ax.set_title(f"{rec['row']}: {verdict}, Δ {rec['joint_delta']:+.3f} {rec['joint_delta_unit']}", fontsize=9)
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("z (m)")
    fig.suptitle(f"{ep_id}: {records[0]['instruction']!r} ({records[0]['part']})", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def render_rollout(
    sim: SimScene, trajectory: Trajectory, frames: int = 5, size: tuple[int, int] = (240, 320)
) -> list[np.ndarray]:
    """``frames`` RGB images of the trajectory executed from the initial state, from the sensor's viewpoint, with
    MuJoCo's offscreen renderer (headless: ``MUJOCO_GL=egl``); raises when no OpenGL context can be made."""
    import mujoco

    renderer = mujoco.Renderer(sim.model, *size)
    ep = sim.episode
    d = np.asarray(ep.look_at) - np.asarray(ep.sensor_origin)
    cam = mujoco.MjvCamera()
    cam.lookat[:] = ep.look_at
    cam.distance = float(np.linalg.norm(d))
    cam.azimuth = float(np.degrees(np.arctan2(d[1], d[0])))
    cam.elevation = float(np.degrees(np.arcsin(d[2] / np.linalg.norm(d))))
    opt = mujoco.MjvOption()
    opt.geomgroup[:] = [0, 1, 1, 1, 0, 0]  # visual meshes, gripper, support; not the collision shapes
    shots: list[np.ndarray] = []
    count = [0]

    def grab(data: Any) -> None:
        count[0] += 1
        if count[0] % 20 == 1:
            renderer.update_scene(data, camera=cam, scene_option=opt)
            shots.append(renderer.render().copy())

    sim.reset()
    execute(sim.model, sim.data, trajectory, on_sample=grab)
    renderer.close()
    if not shots:
        return []
    pick = np.linspace(0, len(shots) - 1, min(frames, len(shots))).round().astype(int)
    return [shots[i] for i in pick]


def rollout_strip(records: Sequence[dict[str, Any]], builder: SceneBuilder, seed: int, path: Path) -> None:
    """Rendered frames of one episode, a row of frames per planner; falls back to :func:`rollout_png` without GL."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    name, index = records[0]["episode"].rsplit("-e", 1)
    sim = SimScene(builder, draw_episode(builder, name, int(index), seed))
    try:
        strips = []
        for rec in records:
            t = rec["trajectory"]
            traj = (
                None if t is None else Trajectory(np.asarray(t["gripper"], np.int8), t["positions"], t["orientations"])
            )
            strips.append([] if traj is None else render_rollout(sim, traj))
    except Exception:  # no OpenGL context here: the plotted paths instead
        rollout_png(records, builder, seed, path)
        return
    n = max(1, max(len(s) for s in strips))
    fig, axes = plt.subplots(len(records), n, figsize=(2.6 * n, 2.2 * len(records)), squeeze=False)
    for r, (rec, shots) in enumerate(zip(records, strips, strict=True)):
        for c in range(n):
            ax = axes[r][c]
            ax.set_axis_off()
            if c < len(shots):
                ax.imshow(shots[c])
        verdict = "success" if rec["success"] else rec["failure_stage"]
        axes[r][0].set_title(f"{rec['row']}: {verdict}, Δ {rec['joint_delta']:+.3f} {rec['joint_delta_unit']}",
                             fontsize=8, loc="left")  # fmt: skip
    fig.suptitle(f"{records[0]['episode']}: {records[0]['instruction']!r}", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def write_outputs(
    records: Sequence[dict[str, Any]],
    out: Path,
    meta: dict[str, Any],
    builder: SceneBuilder | None = None,
    seed: int = 0,
) -> dict[str, Path]:
    """``report.json``, ``table.md`` and (with a builder) one roll-out PNG per part kind in ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    s = summary(records)
    paths = {"report": out / "report.json", "table": out / "table.md"}
    paths["report"].write_text(json.dumps({"meta": meta, "summary": s, "episodes": list(records)}, indent=1))
    paths["table"].write_text(table_markdown(s))
    if builder is not None:
        for kind in sorted({r["part_kind"] for r in records}):
            first = next(r["episode"] for r in records if r["part_kind"] == kind)
            p = out / f"rollout-{kind}.png"
            rollout_strip([r for r in records if r["episode"] == first], builder, seed, p)
            paths[f"rollout-{kind}"] = p
    return paths


# ---- the command line shared by ``dme sim-eval`` (in process) and ``dme sim-eval --url`` (over HTTP) -----------


def add_run_arguments(p: argparse.ArgumentParser, rows: Sequence[str]) -> None:
    """The options both runners take: episodes, objects, split, rows, seed, out, no-png, free-base."""
    p.add_argument("--episodes", type=int, default=30, help="episodes in all (round robin over the objects)")
    p.add_argument("--objects", default="", help="comma-separated objects (default: those of --split)")
    p.add_argument("--split", choices=("val", "test", "all"), default="val")
    p.add_argument("--rows", default=",".join(rows), help=f"comma-separated rows of {tuple(rows)}")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--no-png", action="store_true")
    p.add_argument(
        "--free-base", action="store_true", help="stand the appliances (not window, faucet) free on the support"
    )


def resolve_run(args: argparse.Namespace, rows: Sequence[str]) -> tuple[list[str], list[str]]:
    """(objects, rows) of the parsed options; exits with a message naming the bad option."""
    from dme.data.libero.objects import OBJECTS

    split_objects = [n for n, s in OBJECTS.items() if args.split in ("all", s.split)]
    objects = [o.strip() for o in args.objects.split(",") if o.strip()] or split_objects
    bad = [o for o in objects if o not in split_objects]
    if bad:
        raise SystemExit(f"--objects: {bad} not objects of split {args.split!r} ({split_objects})")
    names = [r.strip() for r in args.rows.split(",") if r.strip()]
    if not names or any(r not in rows for r in names):
        raise SystemExit(f"--rows: choose from {tuple(rows)}, got {args.rows!r}")
    if args.episodes < 1:
        raise SystemExit(f"--episodes must be at least 1, got {args.episodes}")
    return objects, names


def run_and_report(
    args: argparse.Namespace,
    builder: SceneBuilder,
    objects: Sequence[str],
    planners: dict[str, Callable[[SimScene], Plan]],
    names: Sequence[str],
    meta: dict[str, Any],
) -> int:
    """Run the episodes of ``names`` with their planners, write the outputs and print the table."""
    print(f"sim-eval: {args.episodes} episodes of {list(objects)}, rows {list(names)}, seed {args.seed}", flush=True)
    t0 = time.perf_counter()
    records = evaluate(builder, objects, [(r, planners[r]) for r in names], args.episodes, args.seed,
                       log=lambda s: print(s, flush=True), free_base=args.free_base)  # fmt: skip
    meta = {**meta, "objects": list(objects), "split": args.split, "seed": args.seed, "episodes": args.episodes}
    meta.update(rows=list(names), free_base=args.free_base, wall_s=round(time.perf_counter() - t0, 1))
    paths = write_outputs(records, Path(args.out), meta, None if args.no_png else builder, args.seed)
    print(table_markdown(summary(records)))
    print("wrote " + ", ".join(str(p) for p in paths.values()), file=sys.stderr)
    return 0
