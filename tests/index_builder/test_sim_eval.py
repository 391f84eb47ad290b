"""``dme sim-eval`` end to end on a tiny artifact (index_builder.testing): one short_cabinet episode through the
scene path, executed in MuJoCo, gives a well-formed record and the report files."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from dme.data.libero.assets import ensure_object
from dme.data.libero.scenes import BuildConfig, SceneBuilder
from dme.sensing.depth_camera import DepthCameraConfig
from dme.sim.episode import SimScene, draw_episode, run
from index_builder.artifact import load_artifact
from index_builder.sim_eval import ArtifactPlanners, main
from index_builder.testing import LINEAR_LOADER, build_tiny_artifact, load_linear_model

ROOT = Path(__file__).resolve().parents[2]
CACHE = ROOT / ".cache" / "dme" / "libero-assets"


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> Path:
    ensure_object("short_cabinet", CACHE)
    out = tmp_path_factory.mktemp("art") / "tiny"
    build_tiny_artifact(out)
    return out


def test_one_dme_episode_gives_a_well_formed_record(tiny: Path) -> None:
    builder = SceneBuilder(BuildConfig(camera=DepthCameraConfig(width=640, height=360)), cache=CACHE)
    sim = SimScene(builder, draw_episode(builder, "short_cabinet", 0, 0))
    planners = ArtifactPlanners(load_artifact(tiny, load_linear_model))
    rec = run(sim, planners.dme, row="dme")
    assert rec["row"] == "dme" and rec["object"] == "short_cabinet" and rec["split"] == "val"
    assert isinstance(rec["success"], bool)
    assert (rec["failure_stage"] is None) == rec["success"]
    assert rec["segment_iou"] is not None and 0.0 <= rec["segment_iou"] <= 1.0
    assert rec["trajectory"] is not None and len(rec["trajectory"]["positions"]) == 15
    assert rec["plan"]["demo_id"] and rec["sim_steps"] > 0
    json.dumps(rec)  # JSON-ready
    blind = run(sim, planners.blind, row="blind")
    assert blind["segment_iou"] == rec["segment_iou"]  # the same chosen segment


def test_command_writes_report_and_table(tiny: Path, tmp_path: Path) -> None:
    out = tmp_path / "sim"
    argv = ["--artifact", str(tiny), "--model-loader", LINEAR_LOADER, "--episodes", "1", "--objects", "short_cabinet"]
    assert main([*argv, "--rows", "expert,blind", "--out", str(out), "--no-png"]) == 0
    report = json.loads((out / "report.json").read_text())
    assert [e["row"] for e in report["episodes"]] == ["expert", "blind"]
    assert "| expert |" in (out / "table.md").read_text()
    with pytest.raises(SystemExit, match="--objects"):
        main([*argv[:6], "--objects", "faucet", "--out", str(out)])


def test_dme_command_routes_to_the_right_process() -> None:
    from dme.commands.external import command_line
    from dme.commands.sim_eval import uses_service

    assert command_line("sim-eval", ["--out", "x"])[1:4] == ["-m", "index_builder", "sim-eval"]
    assert command_line("evaluate-scenes", ["--out", "x"])[1:4] == ["-m", "index_builder", "evaluate-scenes"]
    assert uses_service(["--url", "http://h:8000", "--out", "x"]) and uses_service(["--url=http://h"])
    assert not uses_service(["--out", "x"])


def test_dme_icp_plans_from_the_same_retrieval_with_its_fit(tiny: Path) -> None:
    import numpy as np

    builder = SceneBuilder(BuildConfig(camera=DepthCameraConfig(width=640, height=360)), cache=CACHE)
    sim = SimScene(builder, draw_episode(builder, "short_cabinet", 0, 0))
    planners = ArtifactPlanners(load_artifact(tiny, load_linear_model))
    plain, icp = planners.dme(sim), planners.dme_icp(sim)
    assert plain.trajectory is not None and icp.trajectory is not None
    assert plain.info["demo_id"] == icp.info["demo_id"]  # one retrieval, two frames
    a, b = plain.info["registration"], icp.info["registration"]
    assert not a["refined"] and a["fitness"] == a["initial_fitness"]  # none: the candidate's frame, scored
    assert 0.0 <= b["fitness"] <= 1.0 and b["initial_fitness"] == a["fitness"]
    same = np.allclose(plain.trajectory.positions, icp.trajectory.positions)
    assert same != b["refined"]  # the icp row's waypoints moved exactly when the frame was refined


def test_lang_grid_nn_rows_plan_on_the_chosen_segment(tiny: Path) -> None:
    builder = SceneBuilder(BuildConfig(camera=DepthCameraConfig(width=640, height=360)), cache=CACHE)
    sim = SimScene(builder, draw_episode(builder, "short_cabinet", 0, 0))
    planners = ArtifactPlanners(load_artifact(tiny, load_linear_model))
    nn, nn_icp, dme = planners.lang_grid_nn(sim), planners.lang_grid_nn_icp(sim), planners.dme(sim)
    assert nn.trajectory is not None and len(nn.trajectory) == 15
    assert (nn.segment == dme.segment).all()  # the same chosen segment as every artifact row
    assert nn.info["demo_id"] == nn_icp.info["demo_id"] and nn.info["similarity"] > 0
    assert nn.info["registration"]["refined"] is False and "refined" in nn_icp.info["registration"]


def test_fit_grasp_executes_the_fitted_trajectory(tiny: Path) -> None:
    """--fit-grasp plans the same retrieval, its trajectory fitted to the chosen segment (the reference: the fit of
    the library's trajectory to that segment, mapped with the same frame)."""
    import numpy as np

    from dme.geometry.grasp_fit import fit_to_part
    from dme.trajectory import transform

    builder = SceneBuilder(BuildConfig(camera=DepthCameraConfig(width=640, height=360)), cache=CACHE)
    artifact = load_artifact(tiny, load_linear_model)
    for e in range(3):
        sim = SimScene(builder, draw_episode(builder, "short_cabinet", e, 0))
        plain, fitted = ArtifactPlanners(artifact).dme(sim), ArtifactPlanners(artifact, fit_grasp=True).dme(sim)
        assert plain.info["demo_id"] == fitted.info["demo_id"] and "grasp_fit" not in plain.info
        cand, _, _ = ArtifactPlanners(artifact).choice(sim)
        lib = artifact.library
        row = next(r for r, en in enumerate(lib.entries) if en.demo_id == fitted.info["demo_id"])
        T = np.asarray(cand.frame, np.float64)
        seg = (sim.observe().points[cand.indices].astype(np.float64) - T[:3, 3]) @ T[:3, :3]
        ref, info = fit_to_part(lib.normalized_trajectory(row), seg, bool(cand.panel))
        assert fitted.info["grasp_fit"] == info.to_json()
        np.testing.assert_allclose(fitted.trajectory.positions, transform(ref, T).positions, atol=1e-9)
        np.testing.assert_allclose(plain.trajectory.positions, transform(lib.normalized_trajectory(row), T).positions)
