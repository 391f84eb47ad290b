"""Closed-loop MuJoCo episodes (:mod:`dme.sim`) planned by a running service over HTTP.

    dme sim-eval --url http://localhost:8000 --episodes 30 --split val --out runs/sim-eval-http
    python -m dme.sim.http --url http://localhost:8000 ...      # the same

Rows: ``expert`` (ground truth, :func:`dme.sim.episode.expert_plan`) and ``dme``: the episode's depth view
(float32 x, y, z) and instruction go to ``POST /v1/infer`` with the sensor origin, as ``dme_client`` sends them;
the best trajectory's scene-frame waypoints are executed and the answer's segment is scored against the
instructed part; ``dme+icp``: the same with ``refine=icp`` (the answer's fit is kept in the record). A refused
request (4xx / 5xx, no connection) is a ``no plan`` episode with the error in its record. Plain ``urllib`` (the
core does not depend on the client package). Writes what ``dme sim-eval`` writes.
"""

from __future__ import annotations

import argparse
import json
import time
import urllib.error
import urllib.parse
import urllib.request
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from dme.data.types import Gripper, Trajectory
from dme.sim.episode import Plan, SimScene, default_builder, expert_plan
from dme.sim.evaluate import add_run_arguments, resolve_run, run_and_report

ROWS = ("expert", "dme", "dme+icp")


def infer_scene(
    url: str,
    points: np.ndarray,
    instruction: str,
    sensor_origin: Sequence[float],
    timeout_s: float = 120.0,
    refine: str | None = None,
) -> dict[str, Any]:
    """The service's JSON answer to one scene request (``refine``: none | icp, default the server's); raises
    ``urllib.error.URLError`` / ``HTTPError``."""
    params = [
        ("k", "1"),
        ("instruction", instruction),
        ("sensor_origin", ",".join(repr(float(v)) for v in sensor_origin)),
    ]
    if refine is not None:
        params.append(("refine", refine))
    query = urllib.parse.urlencode(params)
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
    info = {"score": round(float(best["score"]), 5), "demo_id": best.get("demo_id")}
    if best.get("fit") is not None:
        info["registration"] = best["fit"]
    return Plan(traj, seg, info)


def http_planner(url: str, timeout_s: float = 120.0, refine: str | None = None) -> Callable[[SimScene], Plan]:
    """A planner that asks the service at ``url`` for the episode's instruction on the episode's view."""

    def plan(sim: SimScene) -> Plan:
        view = sim.observe()
        t0 = time.perf_counter()
        try:
            answer = infer_scene(url, view.points, sim.episode.text, view.sensor_origin, timeout_s, refine)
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
    p.add_argument("--timeout-s", type=float, default=120.0, help="per request")
    add_run_arguments(p, ROWS)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    objects, names = resolve_run(args, ROWS)
    planners = {
        "expert": expert_plan,
        "dme": http_planner(args.url, args.timeout_s, "none"),
        "dme+icp": http_planner(args.url, args.timeout_s, "icp"),
    }
    return run_and_report(args, default_builder(), objects, planners, names, {"url": args.url})


if __name__ == "__main__":
    raise SystemExit(main())
