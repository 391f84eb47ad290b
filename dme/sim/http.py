"""Closed-loop MuJoCo episodes (:mod:`dme.sim`) planned by a running service over HTTP.

    dme sim-eval --url http://localhost:8000 --episodes 30 --split val --out runs/sim-eval-http
    python -m dme.sim.http --url http://localhost:8000 ...      # the same

Rows: ``expert`` (ground truth, :func:`dme.sim.episode.expert_plan`) and ``dme``: the episode's depth view
(float32 x, y, z) and instruction go to ``POST /v1/infer`` with the sensor origin, as ``dme_client`` sends them;
the best trajectory's scene-frame waypoints are executed and the answer's segment is scored against the
instructed part. A refused request (4xx / 5xx, no connection) is a ``no plan`` episode with the error in its
record. Plain ``urllib`` (the core does not depend on the client package). Writes what ``dme sim-eval`` writes.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import urllib.error
import urllib.parse
import urllib.request
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from dme.data.libero.objects import OBJECTS
from dme.data.types import Gripper, Trajectory
from dme.sim.episode import Plan, SimScene, default_builder, expert_plan
from dme.sim.evaluate import evaluate, summary, table_markdown, write_outputs

ROWS = ("expert", "dme")


def infer_scene(
    url: str, points: np.ndarray, instruction: str, sensor_origin: Sequence[float], timeout_s: float = 120.0
) -> dict[str, Any]:
    """The service's JSON answer to one scene request; raises ``urllib.error.URLError`` / ``HTTPError``."""
    query = urllib.parse.urlencode(
        [("k", "1"), ("instruction", instruction), ("sensor_origin", ",".join(repr(float(v)) for v in sensor_origin))]
    )
    body = np.ascontiguousarray(points, dtype="<f4").tobytes()
    req = urllib.request.Request(
        f"{url.rstrip('/')}/v1/infer?{query}", data=body, method="POST",
        headers={"Content-Type": "application/octet-stream"},
    )  # fmt: skip
    with urllib.request.urlopen(req, timeout=timeout_s) as resp:
        return json.loads(resp.read())


def plan_from_answer(answer: dict[str, Any]) -> Plan:
    """The best trajectory (scene frame) and the segment of the first step of a ``/v1/infer`` answer."""
    steps = answer.get("steps") or []
    if not steps or not steps[0].get("trajectories"):
        return Plan(None, info={"error": "the service returned no trajectory"})
    step = steps[0]
    best = step["trajectories"][0]
    wp = best["waypoints_scene"]
    traj = Trajectory(
        np.array([Gripper.parse(w["gripper"]) for w in wp], np.int8),
        np.asarray([w["position"] for w in wp], np.float64),
        np.asarray([w["orientation"] for w in wp], np.float64),
    )
    seg = np.asarray(step["segment"]["point_indices"], np.int64)
    return Plan(traj, seg, {"score": round(float(best["score"]), 5), "demo_id": best.get("demo_id")})


def http_planner(url: str, timeout_s: float = 120.0) -> Callable[[SimScene], Plan]:
    """A planner that asks the service at ``url`` for the episode's instruction on the episode's view."""

    def plan(sim: SimScene) -> Plan:
        view = sim.observe()
        t0 = time.perf_counter()
        try:
            answer = infer_scene(url, view.points, sim.episode.text, view.sensor_origin, timeout_s)
        except urllib.error.HTTPError as e:
            return Plan(None, info={"error": f"HTTP {e.code}: {e.read()[:300].decode(errors='replace')}"})
        except (urllib.error.URLError, TimeoutError, OSError) as e:
            return Plan(None, info={"error": f"no answer: {e}"})
        out = plan_from_answer(answer)
        out.info["http_s"] = round(time.perf_counter() - t0, 3)
        return out

    return plan


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="dme sim-eval --url", description=__doc__, formatter_class=argparse.RawTextHelpFormatter
    )
    p.add_argument("--url", required=True, help="the service's base URL")
    p.add_argument("--episodes", type=int, default=30)
    p.add_argument("--objects", default="", help="comma-separated objects (default: those of --split)")
    p.add_argument("--split", choices=("val", "test", "all"), default="val")
    p.add_argument("--rows", default=",".join(ROWS), help=f"comma-separated rows of {ROWS}")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True)
    p.add_argument("--no-png", action="store_true")
    p.add_argument("--free-base", action="store_true")
    p.add_argument("--timeout-s", type=float, default=120.0, help="per request")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    split_objects = [n for n, s in OBJECTS.items() if args.split in ("all", s.split)]
    objects = [o.strip() for o in args.objects.split(",") if o.strip()] or split_objects
    if any(o not in split_objects for o in objects):
        raise SystemExit(f"--objects: {objects} not all objects of split {args.split!r} ({split_objects})")
    names = [r.strip() for r in args.rows.split(",") if r.strip()]
    if not names or any(r not in ROWS for r in names):
        raise SystemExit(f"--rows: choose from {ROWS}, got {args.rows!r}")
    if args.episodes < 1:
        raise SystemExit(f"--episodes must be at least 1, got {args.episodes}")
    builder = default_builder()
    planners = {"expert": expert_plan, "dme": http_planner(args.url, args.timeout_s)}
    t0 = time.perf_counter()
    records = evaluate(
        builder, objects, [(r, planners[r]) for r in names], args.episodes, args.seed,
        log=lambda s: print(s, flush=True), free_base=args.free_base,
    )  # fmt: skip
    meta = {"url": args.url, "objects": objects, "split": args.split, "seed": args.seed, "episodes": args.episodes}
    meta.update(rows=names, free_base=args.free_base, wall_s=round(time.perf_counter() - t0, 1))
    paths = write_outputs(records, Path(args.out), meta, None if args.no_png else builder, args.seed)
    print(table_markdown(summary(records)))
    print("wrote " + ", ".join(str(p) for p in paths.values()), file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
