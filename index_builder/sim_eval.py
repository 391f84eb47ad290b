"""``dme sim-eval``: closed-loop success in MuJoCo of the scripted expert, the artifact's scene path and a blind
baseline (:mod:`dme.sim`).

    dme sim-eval --artifact artifacts/default --episodes 30 --split val --seed 0 --out runs/sim-eval
    python -m index_builder sim-eval --help

Rows: ``expert`` (ground truth: :func:`dme.sim.episode.expert_plan`); ``dme`` (the service's scene path in process,
:mod:`index_builder.scene_path`: segment → choose → part-frame inputs → retrieve, the top trajectory mapped into
the scene with the chosen candidate's frame, :func:`part_to_scene`); ``blind`` (the same chosen segment, then:
approach its centroid from the sensor's side with open fingers, close, pull 10 cm back towards the sensor, let
go). Pose refinement of the retrieved trajectory (e.g. ICP of the library part to the observed part) plugs in at
:func:`part_to_scene`. Writes ``report.json``, ``table.md`` and roll-out PNGs (:func:`dme.sim.evaluate.write_outputs`).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from dme.data.types import Gripper, Trajectory
from dme.sim.episode import Plan, SimScene, default_builder, expert_plan, tool_frame
from dme.sim.evaluate import add_run_arguments, resolve_run, run_and_report
from dme.trajectory import transform
from index_builder import scene_path
from index_builder.artifact import Artifact

ROWS = ("expert", "dme", "blind")


def part_to_scene(cand: Any, trajectory: Trajectory, points: np.ndarray) -> Trajectory:
    """The retrieved (part-frame) trajectory in the scene: the candidate's frame, unrefined. The hook for pose
    refinement: replace the frame with one registered to ``points[cand.indices]``."""
    return transform(trajectory, np.asarray(cand.frame, np.float64))


class ArtifactPlanners:
    """The artifact's choice of segment for an episode (computed once, shared by the dme and blind rows)."""

    def __init__(self, artifact: Artifact) -> None:
        self.artifact = artifact
        self._choice: dict[str, tuple[Any, float, float]] = {}

    def choice(self, sim: SimScene) -> tuple[Any, float, float]:
        ep = sim.episode
        if ep.id not in self._choice:
            view = sim.observe()
            origin = np.asarray(view.sensor_origin, np.float64)
            t0 = time.perf_counter()
            cands = scene_path.segment(view.points, origin, artifact=self.artifact)
            picked = scene_path.choose(self.artifact, cands, view.points, origin, [ep.text]) if cands else [(None, 0.0)]
            self._choice = {ep.id: (picked[0][0], picked[0][1], time.perf_counter() - t0)}
        return self._choice[ep.id]

    def dme(self, sim: SimScene) -> Plan:
        cand, score, seg_s = self.choice(sim)
        if cand is None:
            return Plan(None, info={"reason": "no candidate"})
        view = sim.observe()
        origin = np.asarray(view.sensor_origin, np.float64)
        part_pts, others, origin_part = scene_path.part_frame_inputs(cand, view.points, origin)
        scores, ids = scene_path.retrieve_numpy(self.artifact, part_pts, sim.episode.text, 1, others, origin_part)
        lib = self.artifact.library
        row = lib.row_of[int(ids[0])]
        entry = lib.entries[row]
        traj = part_to_scene(cand, lib.normalized_trajectory(row), view.points)
        info = {"score": round(float(scores[0]), 5), "demo_id": entry.demo_id, "instruction": entry.instruction}
        info.update(choice_score=round(score, 5), segment_s=round(seg_s, 3))
        return Plan(traj, np.asarray(cand.indices), info)

    def blind(self, sim: SimScene) -> Plan:
        cand, _score, _ = self.choice(sim)
        if cand is None:
            return Plan(None, info={"reason": "no candidate"})
        view = sim.observe()
        c = view.points[cand.indices].astype(np.float64).mean(0)
        a = c - np.asarray(view.sensor_origin, np.float64)
        a[2] = 0.0  # horizontal approach from the sensor's side
        a /= np.linalg.norm(a)
        q = tool_frame(a, np.cross(a, [0.0, 0.0, 1.0]))  # fingers close vertically
        poses = [(c - 0.10 * a, Gripper.OPEN), (c, Gripper.OPEN), (c, Gripper.CLOSED), (c - 0.10 * a, Gripper.HOLDING)]
        poses += [(c - 0.10 * a, Gripper.OPEN), (c - 0.18 * a, Gripper.OPEN)]
        traj = Trajectory(
            np.array([g for _, g in poses], np.int8), np.stack([p for p, _ in poses]), np.repeat(q[None], len(poses), 0)
        )
        return Plan(traj, np.asarray(cand.indices), {"centroid": np.round(c, 4).tolist()})


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="dme sim-eval", description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--artifact", default="artifacts/default", help="artifact directory (for the dme and blind rows)")
    p.add_argument("--model-loader", default="", help="module:function loading the artifact's model (tests)")
    add_run_arguments(p, ROWS)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    objects, names = resolve_run(args, ROWS)
    planners: dict[str, Callable[[SimScene], Plan]] = {"expert": expert_plan}
    uses_artifact = bool({"dme", "blind"} & set(names))
    if uses_artifact:
        ap = ArtifactPlanners(scene_path.load_scene_artifact(args.artifact, args.model_loader))
        planners.update(dme=ap.dme, blind=ap.blind)
    meta = {"artifact": args.artifact if uses_artifact else None}
    return run_and_report(args, default_builder(), objects, planners, names, meta)


if __name__ == "__main__":
    raise SystemExit(main())
