"""``dme sim-eval``: closed-loop success in MuJoCo of the scripted expert, the artifact's scene path and a blind
baseline (:mod:`dme.sim`).

    dme sim-eval --artifact artifacts/default --episodes 30 --split val --seed 0 --out runs/sim-eval
    python -m index_builder sim-eval --help

Rows: ``expert`` (ground truth: :func:`dme.sim.episode.expert_plan`); ``dme`` (the service's scene path in process,
:mod:`index_builder.scene_path`: segment → choose → part-frame inputs → retrieve, the top trajectory mapped into
the scene with the chosen candidate's frame, :func:`part_to_scene`); ``dme+icp`` (the same retrieval, the frame
refined by point-to-plane ICP of the retrieved demo's library part to the observed segment,
:func:`index_builder.scene_path.refine_frame`; needs an artifact whose library has part points, e.g.
``scripts/add_part_points.py``); ``blind`` (the same chosen segment, then: approach its centroid from the sensor's
side with open fingers, close, pull 10 cm back towards the sensor, let go); ``lang-grid-nn`` (the same segment; the
library pair most similar by bag-of-words cosine of the instruction plus 10³-grid cosine of the segment against the
pair's stored library part, :mod:`dme.evaluation.baselines`' ``lang-grid-nn`` on the artifact's library; the
medoid by DTW-MT of that pair's demos) and ``lang-grid-nn+icp`` (its frame refined like dme+icp). ``--icp-*``
set the ICP (:class:`dme.geometry.registration.RegistrationConfig`); ``--lang-fusion``/``--fusion-language`` the
dme rows' retrieval (:mod:`index_builder.language_fusion`, as the service's ``DME_LANG_FUSION``), ``--motion-intent``
its motion-intent term (:mod:`index_builder.motion_intent`, as ``DME_MOTION_INTENT``); ``--fit-grasp`` fits the
trajectory of every artifact row (dme, lang-grid-nn, ± icp) to the segment before it is executed
(:mod:`dme.geometry.grasp_fit`, as the service's ``DME_FIT_GRASP``). Writes
``report.json``, ``table.md`` and roll-out PNGs (:func:`dme.sim.evaluate.write_outputs`).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict
from typing import Any

import numpy as np

from dme.data.types import Gripper, Trajectory
from dme.evaluation.fusion import FUSION_LANGUAGES, unit_rows
from dme.geometry.registration import Registration, RegistrationConfig
from dme.sim.episode import Plan, SimScene, default_builder, expert_plan, tool_frame
from dme.sim.evaluate import add_run_arguments, resolve_run, run_and_report
from dme.trajectory import transform
from index_builder import scene_path
from index_builder.artifact import Artifact

ROWS = ("expert", "dme", "dme+icp", "lang-grid-nn", "lang-grid-nn+icp", "blind")


def part_to_scene(cand: Any, trajectory: Trajectory, registration: Registration | None = None) -> Trajectory:
    """The retrieved (part-frame) trajectory in the scene: with the refined frame of ``registration`` when given
    (:func:`index_builder.scene_path.refine_frame`), else the candidate's frame."""
    frame = cand.frame if registration is None else registration.transform
    return transform(trajectory, np.asarray(frame, np.float64))


def registration_info(reg: Registration) -> dict[str, Any]:
    """What an episode record keeps of a refinement."""
    return {
        "fitness": round(reg.fitness, 4),
        "rmse": round(reg.rmse, 5),
        "initial_fitness": round(reg.initial_fitness, 4),
        "initial_rmse": round(reg.initial_rmse, 5),
        "refined": reg.refined,
        "reason": reg.reason,
        "icp_ms": round(reg.elapsed_ms, 2),
        **{k: round(v, 4) for k, v in reg.extras.items()},
    }


class ArtifactPlanners:
    """The artifact's choice of segment and retrieval for an episode (computed once, shared by the dme, dme+icp
    and blind rows)."""

    def __init__(
        self,
        artifact: Artifact,
        icp: RegistrationConfig | None = None,
        lang_fusion: float = 0.0,
        fusion_language: str = "bow",
        motion_intent: float = 0.0,
        fit_grasp: bool = False,
    ) -> None:
        from dme.geometry.grasp_fit import GraspFitConfig

        self.artifact = artifact
        self.fit = GraspFitConfig() if fit_grasp else None
        self.icp = icp or RegistrationConfig()
        self.lang_fusion, self.fusion_language, self.motion_intent = lang_fusion, fusion_language, motion_intent
        self._choice: dict[str, tuple[Any, float, float]] = {}
        self._retrieval: dict[str, tuple[int, float]] = {}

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

    def retrieval(self, sim: SimScene, cand: Any) -> tuple[int, float]:
        """(library row, score) of the top trajectory for the episode's chosen segment."""
        ep = sim.episode
        if ep.id not in self._retrieval:
            view = sim.observe()
            origin = np.asarray(view.sensor_origin, np.float64)
            part_pts, others, origin_part = scene_path.part_frame_inputs(cand, view.points, origin)
            scores, ids = scene_path.retrieve_numpy(
                self.artifact, part_pts, ep.text, 1, others, origin_part, self.lang_fusion, self.fusion_language,
                self.motion_intent,
            )  # fmt: skip
            self._retrieval = {ep.id: (self.artifact.library.row_of[int(ids[0])], float(scores[0]))}
        return self._retrieval[ep.id]

    def _dme(self, sim: SimScene, refine: str) -> Plan:
        cand, score, seg_s = self.choice(sim)
        if cand is None:
            return Plan(None, info={"reason": "no candidate"})
        row, top = self.retrieval(sim, cand)
        lib = self.artifact.library
        entry = lib.entries[row]
        info: dict[str, Any] = {"score": round(top, 5), "demo_id": entry.demo_id, "instruction": entry.instruction}
        info.update(choice_score=round(score, 5), segment_s=round(seg_s, 3))
        return self._execute(sim, cand, row, refine, info)

    def _execute(self, sim: SimScene, cand: Any, row: int, refine: str, info: dict[str, Any]) -> Plan:
        """The plan that executes library row ``row`` on ``cand``: its frame refined by ``refine``, the trajectory
        fitted to the segment when ``fit_grasp`` (:func:`index_builder.scene_path.fitted_trajectory`)."""
        points = sim.observe().points
        reg = scene_path.refine_frame(self.artifact, row, cand, points, refine, self.icp)
        traj, fitted = scene_path.fitted_trajectory(self.artifact, row, cand, points, reg.transform, self.fit)
        info["registration"] = registration_info(reg)  # reg.transform: cand.frame for "none"
        if self.fit is not None:
            info["grasp_fit"] = fitted.to_json()
        return Plan(part_to_scene(cand, traj, reg), np.asarray(cand.indices), info)

    def dme(self, sim: SimScene) -> Plan:
        return self._dme(sim, "none")

    def dme_icp(self, sim: SimScene) -> Plan:
        return self._dme(sim, "icp")

    def _nn_tables(self) -> tuple[Any, np.ndarray, np.ndarray, list[list[int]]]:
        """(vocabulary, unit bag-of-words rows, unit grid rows, library rows) per library pair (cached)."""
        if not hasattr(self, "_nn"):
            from dme.grids import coarse_grid
            from dme.language import Vocabulary, tokenize

            lib = self.artifact.library
            pairs: dict[int, list[int]] = {}
            for row, e in enumerate(lib.entries):
                if lib.part_cloud(row) is not None:
                    pairs.setdefault(e.pair_id, []).append(row)
            if not pairs:
                raise SystemExit("lang-grid-nn: the artifact's library has no part points (scripts/add_part_points.py)")
            rows = list(pairs.values())
            texts = [tokenize(lib.entries[r[0]].instruction or "") for r in rows]
            vocab = Vocabulary.build(texts)
            bow = unit_rows(np.stack([vocab.bag_of_words(t) for t in texts]))
            grids = unit_rows(np.stack([coarse_grid(lib.part_cloud(r[0])).reshape(-1) for r in rows]))
            self._nn = (vocab, bow, grids, rows)
        return self._nn

    def _lang_grid_nn(self, sim: SimScene, refine: str) -> Plan:
        from dme.dtw_mt import dtw_mt_matrix
        from dme.grids import coarse_grid
        from dme.language import tokenize

        cand, score, _ = self.choice(sim)
        if cand is None:
            return Plan(None, info={"reason": "no candidate"})
        vocab, bow, grids, rows = self._nn_tables()
        q_bow = unit_rows(vocab.bag_of_words(tokenize(sim.episode.text))[None])[0]
        q_grid = unit_rows(coarse_grid(cand.part_points()).reshape(1, -1))[0]
        sim_ = bow @ q_bow + grids @ q_grid
        best = np.nonzero(sim_ >= sim_.max() - 1e-9)[0]
        pool = [r for i in best for r in rows[i]]
        lib = self.artifact.library
        trajs = [lib.normalized_trajectory(r) for r in pool]
        d = dtw_mt_matrix(trajs, progress=False, use_cache=False) if len(pool) > 1 else np.zeros((1, 1))
        row = pool[int(np.argmin(d.sum(1)))]
        info: dict[str, Any] = {"similarity": round(float(sim_.max()), 5), "demo_id": lib.entries[row].demo_id}
        info.update(instruction=lib.entries[row].instruction, choice_score=round(score, 5))
        return self._execute(sim, cand, row, refine, info)

    def lang_grid_nn(self, sim: SimScene) -> Plan:
        return self._lang_grid_nn(sim, "none")

    def lang_grid_nn_icp(self, sim: SimScene) -> Plan:
        return self._lang_grid_nn(sim, "icp")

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
    d = RegistrationConfig()
    p.add_argument("--icp-max-correspondence", type=float, default=d.max_correspondence, help="m (dme+icp)")
    p.add_argument("--icp-max-translation", type=float, default=d.max_translation, help="m (dme+icp)")
    p.add_argument("--icp-max-rotation", type=float, default=d.max_rotation_deg, help="degrees (dme+icp)")
    p.add_argument("--icp-iterations", type=int, default=d.iterations, help="(dme+icp)")
    p.add_argument(
        "--icp-estimation", choices=("point_to_plane", "point_to_point", "translation"), default=d.estimation
    )
    p.add_argument("--lang-fusion", type=float, default=0.0, help="dme rows: language-fusion weight (0 = off)")
    p.add_argument("--fusion-language", choices=FUSION_LANGUAGES, default="bow", help="dme rows: its similarity")
    p.add_argument(
        "--motion-intent", type=float, default=0.0,
        help="dme rows: motion-intent weight (index_builder.motion_intent; 0 = off)",
    )  # fmt: skip
    p.add_argument(
        "--fit-grasp", action="store_true",
        help="artifact rows: fit the trajectory to the segment before executing it (dme.geometry.grasp_fit; off by "
        "default, as DME_FIT_GRASP)",
    )  # fmt: skip
    add_run_arguments(p, ROWS)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    objects, names = resolve_run(args, ROWS)
    planners: dict[str, Callable[[SimScene], Plan]] = {"expert": expert_plan}
    uses_artifact = bool(set(ROWS[1:]) & set(names))
    icp = RegistrationConfig(
        max_correspondence=args.icp_max_correspondence,
        max_translation=args.icp_max_translation,
        max_rotation_deg=args.icp_max_rotation,
        iterations=args.icp_iterations,
        estimation=args.icp_estimation,
    )
    if uses_artifact:
        if not args.lang_fusion >= 0:
            raise SystemExit(f"--lang-fusion must be a weight >= 0, got {args.lang_fusion}")
        if not args.motion_intent >= 0:
            raise SystemExit(f"--motion-intent must be a weight >= 0, got {args.motion_intent}")
        artifact = scene_path.load_scene_artifact(args.artifact, args.model_loader)
        ap = ArtifactPlanners(artifact, icp, args.lang_fusion, args.fusion_language, args.motion_intent, args.fit_grasp)
        planners.update({"dme": ap.dme, "dme+icp": ap.dme_icp, "blind": ap.blind})
        planners.update({"lang-grid-nn": ap.lang_grid_nn, "lang-grid-nn+icp": ap.lang_grid_nn_icp})
    meta: dict[str, Any] = {"artifact": args.artifact if uses_artifact else None}
    if uses_artifact:
        meta["retrieval"] = {
            "lang_fusion": args.lang_fusion,
            "fusion_language": args.fusion_language,
            "motion_intent": args.motion_intent,
            "fit_grasp": args.fit_grasp,
        }
    if {"dme+icp", "lang-grid-nn+icp"} & set(names):
        meta["icp"] = asdict(icp)
    return run_and_report(args, default_builder(), objects, planners, names, meta)


if __name__ == "__main__":
    raise SystemExit(main())
