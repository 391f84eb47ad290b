"""The motion-intent term (index_builder.motion_intent) on a library whose demonstrations do known motions.

pytest tests/index_builder/test_motion_intent.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dme.data.dataset import Dataset
from dme.data.types import Demonstration, Instruction, Pair, Part, Trajectory
from index_builder.artifact import Artifact, load_artifact
from index_builder.builder import BuildConfig, build_artifact
from index_builder.language_fusion import fuse_retrieved
from index_builder.motion_intent import (
    INTENT_FLOOR,
    intent_log_probs,
    names_face,
    predicted_kind,
    prepare,
    row_kind,
)
from index_builder.scene_path import retrieve_numpy
from index_builder.testing import LinearModel, load_linear_model

INTO = Rotation.from_matrix(np.column_stack([[0.0, 0, -1], [0, 1, 0], [1, 0, 0]])).as_quat()  # tool into the face
PTS = np.random.default_rng(0).normal(scale=0.03, size=(300, 3)).astype(np.float32)


def _traj(grip: list[int], z: list[float], x: list[float] | None = None, turn: list[float] | None = None) -> Trajectory:
    n = len(z)
    pos = np.c_[x or [0.0] * n, np.zeros(n), z]
    rots = [Rotation.from_rotvec([0, 0, a]) * Rotation.from_quat(INTO) for a in (turn or [0.0] * n)]
    return Trajectory(np.array(grip, np.int8), pos, np.stack([r.as_quat() for r in rots]))


def pull(d: float) -> Trajectory:  # grasp at the face, out along the normal
    return _traj([0, 0, 1, 1, 1, 0, 0], [0.15, 0.02, 0.02, 0.02 + d / 2, 0.02 + d, 0.02 + d, 0.2])


def push(d: float) -> Trajectory:  # closed fingers, in by d behind the face and back out
    return _traj([1] * 5, [0.15, 0.03, -d, 0.03 - d / 2, 0.12])


def press(d: float) -> Trajectory:  # a button: millimetres in
    return _traj([1] * 5, [0.15, 0.03, -d, 0.03, 0.12])


def turn(a: float) -> Trajectory:  # grasp, turn about the normal (+: counter-clockwise seen facing the part)
    return _traj([0, 0, 1, 1, 1, 0, 0], [0.15, 0.02, 0.02, 0.02, 0.02, 0.02, 0.2], turn=[0, 0, 0, a / 2, a, a, a])


# (instruction, kind, trajectories of its demos)
PAIRS = [
    ("open the drawer", "pull", [pull(0.1), pull(0.15), pull(0.2), push(0.12)]),  # the last one does the opposite
    ("open the top drawer", "pull", [pull(0.12), pull(0.18), pull(0.1)]),
    ("pull the door open", "pull", [pull(0.2), pull(0.1), pull(0.14)]),
    ("close the drawer", "push", [push(0.1), push(0.15), push(0.2)]),
    ("close the top drawer", "push", [push(0.12), push(0.18), push(0.09)]),
    ("push the door shut", "push", [push(0.2), push(0.11), push(0.16)]),
    ("press the button", "press", [press(0.005), press(0.01), press(0.008)]),
    ("push the red button", "press", [press(0.006), press(0.012), press(0.004)]),
    ("turn the knob to the left", "turn_ccw", [turn(1.2), turn(1.6), turn(0.9)]),
    ("turn the knob to the right", "turn_cw", [turn(-1.2), turn(-1.6), turn(-0.9)]),
]


def _build(tmp: Path, spec: list[tuple[str, str, list[Trajectory]]]) -> Artifact:
    rng = np.random.default_rng(1)
    pairs, demos, folds = [], [], {}
    for p, (text, _, trajs) in enumerate(spec):
        obj = f"obj{p:02d}"
        folds[obj] = 1 + p % 5
        part = Part(f"part_{p}", rng.normal(scale=0.03, size=(200, 3)).astype(np.float32))
        pairs.append(Pair(p, obj, Instruction(text), part=part, part_name=part.name))
        demos += [Demonstration(f"d{p}_{d}", p, t) for d, t in enumerate(trajs)]
    out = tmp / "a"
    ckpt = LinearModel(3).save(tmp / ".ckpt")
    build_artifact(
        BuildConfig(str(ckpt), segments=False), out, load_linear_model, dataset=Dataset("intent", folds, pairs, demos)
    )
    return load_artifact(out, load_linear_model)


@pytest.fixture(scope="module")
def artifact(tmp_path_factory: pytest.TempPathFactory) -> Artifact:
    return _build(tmp_path_factory.mktemp("intent"), PAIRS)


def _kind_of_demo(demo_id: str) -> str:
    p, d = (int(v) for v in demo_id[1:].split("_"))
    return "push" if (p, d) == (0, 3) else PAIRS[p][1]


def test_every_row_gets_the_motion_its_demo_does(artifact: Artifact) -> None:
    lib = artifact.library
    assert [row_kind(artifact, r) for r in range(len(lib))] == [_kind_of_demo(e.demo_id) for e in lib.entries]


def test_the_classifier_reads_the_motion_from_the_words(artifact: Artifact) -> None:
    for text, kind, _ in PAIRS:
        got, p = predicted_kind(artifact, text)
        assert got == kind, (text, got, p)
    assert predicted_kind(artifact, "close the bottom drawer")[0] == "push"  # a wording the library lacks
    assert predicted_kind(artifact, "open the bottom drawer")[0] == "pull"


def test_a_face_is_not_pressed(artifact: Artifact) -> None:
    """The library presses buttons only, so "press" reads as a press; a press on a face is none: its mass goes to
    the other kinds in proportion, and a button keeps it."""
    assert predicted_kind(artifact, "press the button")[0] == "press"
    assert names_face("press the drawer shut") and not names_face("press the red button")
    intent = prepare(artifact)
    q = np.random.default_rng(1).normal(size=intent.coef.shape[1])
    plain, face = np.exp(intent.log_probs(q)) - INTENT_FLOOR, np.exp(intent.log_probs(q, face=True)) - INTENT_FLOOR
    i = intent.kinds.index("press")
    assert plain[i] > 0 and abs(face[i]) < 1e-12
    others = np.arange(len(plain)) != i
    np.testing.assert_allclose(face[others], plain[others] / plain[others].sum(), atol=1e-12)
    got, _ = predicted_kind(artifact, "press the drawer shut")
    assert got != "press"


def test_log_probs_are_of_a_distribution_over_the_kinds(artifact: Artifact) -> None:
    intent = prepare(artifact)
    lp = intent.log_probs(np.random.default_rng(0).normal(size=intent.coef.shape[1]))
    np.testing.assert_allclose((np.exp(lp) - INTENT_FLOOR).sum(), 1.0, atol=1e-9)
    assert set(intent.kinds) == {"pull", "push", "press", "turn_ccw", "turn_cw"}


def test_the_term_adds_weight_times_log_probability(artifact: Artifact) -> None:
    n = len(artifact.library)
    scores, ids = retrieve_numpy(artifact, PTS, "close the drawer", n)
    base_s, base_i = fuse_retrieved(artifact, scores, ids, "close the drawer", 2.0, "bow")
    s, i = fuse_retrieved(artifact, scores, ids, "close the drawer", 2.0, "bow", motion_intent=3.0)
    assert np.all(np.diff(s) <= 1e-12)
    base = dict(zip(base_i.tolist(), base_s.tolist(), strict=True))
    rows = artifact._row_of_id[i]
    want = np.array([base[int(j)] for j in i]) + 3.0 * intent_log_probs(artifact, "close the drawer", rows)
    np.testing.assert_allclose(s, want, atol=1e-9)
    s0, i0 = fuse_retrieved(artifact, scores, ids, "close the drawer", 0.0, "bow", motion_intent=0.0)
    np.testing.assert_array_equal(i0, ids)
    np.testing.assert_array_equal(s0, scores)


def test_the_demos_that_do_what_the_words_say_come_first(artifact: Artifact) -> None:
    """ "open the drawer" has four demos, one of which pushes: with language fusion alone it is the third (the same
    instruction as the three pulls), with the intent term below every pull of that instruction and of its
    neighbours."""
    lib = artifact.library
    n = len(lib)
    scores, ids = retrieve_numpy(artifact, PTS, "open the drawer", n)

    def demos(motion_intent: float) -> list[str]:
        _, fused = fuse_retrieved(artifact, scores, ids, "open the drawer", 4.0, "bow", motion_intent)
        return [lib.entries[lib.row_of[int(j)]].demo_id for j in fused]

    plain, intent = demos(0.0), demos(4.0)
    assert plain.index("d0_3") == 2
    assert [_kind_of_demo(d) for d in intent[:5]] == ["pull"] * 5
    assert intent.index("d0_3") > 4
    for text, kind in (("close the drawer", "push"), ("turn the knob to the right", "turn_cw")):
        scores, ids = retrieve_numpy(artifact, PTS, text, n)
        _, top = fuse_retrieved(artifact, scores, ids, text, 0.0, "bow", motion_intent=4.0)
        assert _kind_of_demo(lib.entries[lib.row_of[int(top[0])]].demo_id) == kind, text


def test_negative_weights_are_refused(artifact: Artifact) -> None:
    scores, ids = retrieve_numpy(artifact, PTS, "open the drawer", 3)
    with pytest.raises(ValueError, match="motion intent"):
        fuse_retrieved(artifact, scores, ids, "open the drawer", 1.0, "bow", motion_intent=-1.0)


def test_a_library_of_one_kind_gives_no_term(tmp_path: Path) -> None:
    """Nothing to tell apart: the term is 0 for every row, so the fused order is language fusion's alone."""
    art = _build(tmp_path, [(t, "pull", [pull(0.1), pull(0.2)]) for t in ("open the drawer", "pull the door open")])
    n = len(art.library)
    np.testing.assert_array_equal(intent_log_probs(art, "close the drawer", np.arange(n)), np.zeros(n))
    scores, ids = retrieve_numpy(art, PTS, "close the drawer", n)
    a = fuse_retrieved(art, scores, ids, "close the drawer", 2.0, "bow")
    b = fuse_retrieved(art, scores, ids, "close the drawer", 2.0, "bow", motion_intent=4.0)
    np.testing.assert_array_equal(a[1], b[1])
