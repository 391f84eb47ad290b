"""Tests of dme/dtw_mt.py: fast kernel vs the slow pure-Python reference, every row of the data pack's
dtw_mt_reference.csv, the all-pairs matrix (symmetry, pairwise parity) and its on-disk cache.

Run: ``pytest tests/test_dtw_mt.py`` (set ``DME_REQUIRE_PACK=1`` to fail instead of skip without the pack).
"""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path

import numpy as np
import pytest

from dme.data.robobarista_derived import default_pack_path
from dme.data.types import Trajectory
from dme.dtw_mt import (
    ALPHA_R,
    ALPHA_T,
    BETA,
    GAMMA,
    default_cache_dir,
    dtw_mt,
    dtw_mt_cross,
    dtw_mt_matrix,
    dtw_mt_reference,
    dtw_mt_reference_with_path_length,
    dtw_mt_with_path_length,
)
from dme.trajectory import interpolate

PACK = Path(os.environ.get("DME_PACK_DIR") or default_pack_path() or "../shared/data/robobarista-derived")

# Rows whose CSV path length differs by one from ours although D(n,m) agrees to < 1e-9 relative: ties in the
# backtracking that are exact in real arithmetic but decided by float rounding, differently in the pack's
# generator and here. The noise comes from arccos near 1: identical orientations give |⟨q̂_a,q̂_b⟩| = 1 − 1 ulp in
# one implementation and 1 in another, and arccos(1 − 1.1e-16) ≈ 1.5e-8 rad; it also bounds the absolute value
# error (measured max 6.8e-8). No operation order tried (numpy/Python norms, dot by sum/einsum/gemm) reproduces the
# generator's rounding. A tolerance-based tie rule (1e-12·D) would leave 3 such rows, so the spec's literal
# exact-comparison rule is kept.
KNOWN_TIE_ROWS = {
    ("c15ceb76-2931-40e2-90d3-a5a6396eaba8_2", "e1b83c24-4655-4997-b0d6-82e946152a4c_2"),
    ("c15ceb76-2931-40e2-90d3-a5a6396eaba8_2", "fc8e9b4d-a3d1-48d4-87ba-802bbb9ff133_2"),
    ("7670c0f4-c512-4de2-81b9-8b5b8826f2d3_1", "bd17718f-ff1d-4d16-a577-c86c668cf3d2_1"),
    ("8c4deb9d-b4ce-43ba-b67b-2a0678d0e781_3", "acf7074e-20fc-4af8-952a-b26fd6a8d5e7_3"),
    ("8c4deb9d-b4ce-43ba-b67b-2a0678d0e781_3", "e5674122-47eb-4027-9df6-be908d6a0f92_3"),
    ("c4f768ec-09be-461f-80cd-20c79fb15cf7_1", "d09a7bae-f8e9-4300-9d26-0c1ce5b660c0_1"),
    ("6d21cf02-dac8-4ef3-8421-699baa4f565c_1", "346a414c-b065-4f85-a758-e10dfac9d675_2"),
    ("da37db3c-e22d-4573-8c05-5725d16c2bcc_2", "c49cbda5-d3f1-4bdc-b8d7-1bea2aa430b4_2"),
}
REL_TOL = 1e-9
ABS_TOL = 1e-7  # arccos conditioning near identical orientations (see above)


def _require_pack() -> Path:
    if not (PACK / "demos.jsonl").is_file():
        msg = f"data pack not found at {PACK} (set DME_REQUIRE_PACK=1 to make this a failure)"
        if os.environ.get("DME_REQUIRE_PACK") == "1":
            pytest.fail(msg)
        pytest.skip(msg)
    return PACK


@pytest.fixture(scope="module")
def pack() -> tuple[dict[str, Trajectory], list[dict[str, str]]]:
    root = _require_pack()
    with open(root / "demos.jsonl") as f:
        demos = [json.loads(line) for line in f]
    trajs = {d["demo_id"]: Trajectory.from_waypoints(d["waypoints"]) for d in demos}
    with open(root / "dtw_mt_reference.csv") as f:
        rows = list(csv.DictReader(f))
    return trajs, rows


def random_trajectory(rng: np.random.Generator, n: int, repeat: bool = False) -> Trajectory:
    g = rng.integers(0, 3, n) if rng.random() < 0.5 else np.sort(rng.integers(0, 3, n))
    p = rng.normal(0, 0.05, (n, 3))
    q = rng.normal(size=(n, 4))
    if repeat:  # runs of identical waypoints: exact cost ties in the DP
        idx = np.sort(rng.integers(0, max(1, n // 3), n))
        g, p, q = g[idx], p[idx], q[idx]
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return Trajectory(g.astype(np.int8), p, q)


def test_constants() -> None:
    assert (ALPHA_T, BETA, GAMMA) == (0.0075, 1.0, 4.0)
    assert abs(ALPHA_R - np.radians(3.75)) < 1e-15


def test_hand_computed_single_waypoints() -> None:
    a = Trajectory(np.array([0], np.int8), [[0.1, 0.0, 0.0]], [[0.0, 0.0, 0.0, 1.0]])
    s = np.sin(np.radians(5.0))
    b = Trajectory(np.array([1], np.int8), [[0.1, 0.03, 0.0]], [[0.0, 0.0, s, np.cos(np.radians(5.0))]])
    w_a, w_b = np.exp(-4 * 0.1), np.exp(-4 * np.hypot(0.1, 0.03))
    want = w_a * w_b * (0.03 / 0.0075 + np.radians(10.0) / np.radians(3.75)) * 2
    assert dtw_mt_with_path_length(a, b) == (pytest.approx(want, rel=1e-12), 1)
    assert dtw_mt(a, a) == 0.0


def test_fast_matches_reference_on_random_trajectories() -> None:
    rng = np.random.default_rng(0)
    cases = [(1, 1), (1, 5), (5, 1), (2, 2), (3, 9), (12, 4)]
    cases += [(int(rng.integers(1, 15)), int(rng.integers(1, 15))) for _ in range(40)]
    for k, (n, m) in enumerate(cases):
        repeat = k % 3 == 0
        a, b = random_trajectory(rng, n, repeat), random_trajectory(rng, m, repeat)
        for interpolated in (True, False) if max(n, m) <= 4 else (True,):  # raw: interpolation makes them long
            v, length = dtw_mt_with_path_length(a, b, interpolated=interpolated)
            rv, rlength = dtw_mt_reference_with_path_length(a, b, interpolated=interpolated)
            assert length == rlength, (n, m, interpolated)
            assert v == pytest.approx(rv, rel=1e-12, abs=1e-14), (n, m, interpolated)
            assert max(len(a), len(b)) <= length <= len(a) + len(b) - 1 or not interpolated


def test_ties_prefer_diagonal_then_up_then_left() -> None:
    # constant trajectories: every cell has the same cost, so all three moves tie everywhere;
    # diagonal first gives max(n, m) cells, then up along the first column.
    p = np.tile([0.05, 0.0, 0.0], (6, 1))
    q = np.tile([0.0, 0.0, 0.0, 1.0], (6, 1))
    a = Trajectory(np.zeros(6, np.int8), p, q)
    b = Trajectory(np.ones(3, np.int8), np.tile([0.05, 0.01, 0.0], (3, 1)), q[:3])
    v, length = dtw_mt_with_path_length(a, b, interpolated=True)
    assert length == 6
    assert (v, length) == dtw_mt_reference_with_path_length(a, b, interpolated=True)


def test_reference_matches_pack_sample(pack: tuple[dict[str, Trajectory], list[dict[str, str]]]) -> None:
    trajs, rows = pack
    for r in rows[::400]:
        v, length = dtw_mt_reference_with_path_length(trajs[r["demo_a"]], trajs[r["demo_b"]])
        ref = float(r["dtw_mt"])
        assert abs(v - ref) <= REL_TOL * abs(ref) + ABS_TOL, r
        assert (r["demo_a"], r["demo_b"]) in KNOWN_TIE_ROWS or length == int(r["path_length"]), r


def test_every_pack_row(pack: tuple[dict[str, Trajectory], list[dict[str, str]]]) -> None:
    """All 7,627 rows: value within 1e-9 relative (+1e-7 absolute), path length exact except 8 known ties."""
    trajs, rows = pack
    assert len(rows) == 7627
    inter = {k: interpolate(t) for k, t in trajs.items()}
    exact_paths = 0
    for r in rows:
        a, b = inter[r["demo_a"]], inter[r["demo_b"]]
        assert (len(a), len(b)) == (int(r["interp_len_a"]), int(r["interp_len_b"]))
        v, length = dtw_mt_with_path_length(a, b, interpolated=True)
        ref, ref_length = float(r["dtw_mt"]), int(r["path_length"])
        if (r["demo_a"], r["demo_b"]) in KNOWN_TIE_ROWS:
            assert abs(length - ref_length) == 1
            assert v * length == pytest.approx(ref * ref_length, rel=1e-9)  # same D(n, m)
            continue
        assert length == ref_length, r
        assert abs(v - ref) <= REL_TOL * abs(ref) + ABS_TOL, (r, v)
        exact_paths += 1
    assert exact_paths == 7627 - len(KNOWN_TIE_ROWS)


def test_matrix_symmetric_and_equal_to_pairwise(tmp_path: Path) -> None:
    rng = np.random.default_rng(5)
    trajs = [random_trajectory(rng, int(rng.integers(1, 8))) for _ in range(9)]
    M = dtw_mt_matrix(trajs, cache_dir=tmp_path, progress=False)
    assert M.shape == (9, 9) and M.dtype == np.float64
    np.testing.assert_array_equal(M, M.T)
    np.testing.assert_array_equal(np.diag(M), 0.0)
    for i in range(9):
        for j in range(i + 1, 9):
            assert M[i, j] == dtw_mt(trajs[i], trajs[j])
    C = dtw_mt_cross(trajs[:3], trajs[3:], cache_dir=tmp_path, progress=False)
    assert C.shape == (3, 6)
    for i in range(3):
        for j in range(6):
            assert C[i, j] == dtw_mt(trajs[i], trajs[3 + j])
    assert dtw_mt_matrix(trajs[:1], use_cache=False).shape == (1, 1)
    assert dtw_mt_cross([], trajs, use_cache=False).shape == (0, 9)


def test_matrix_on_pack_subset_equals_pairwise(pack: tuple[dict[str, Trajectory], list[dict[str, str]]]) -> None:
    trajs = list(pack[0].values())[::60]
    M = dtw_mt_matrix(trajs, use_cache=False, progress=False)
    for i in range(len(trajs)):
        for j in range(i + 1, len(trajs)):
            assert M[i, j] == M[j, i] == dtw_mt(trajs[i], trajs[j])


def test_cache_hit_and_miss(tmp_path: Path) -> None:
    rng = np.random.default_rng(6)
    trajs = [random_trajectory(rng, 4) for _ in range(5)]
    M1 = dtw_mt_matrix(trajs, cache_dir=tmp_path, progress=False)
    files = sorted(tmp_path.iterdir())
    assert len(files) == 1 and files[0].suffix == ".npy"  # atomic write leaves no temp file
    # a hit returns the stored array: overwrite it with a marker to prove it is read, not recomputed
    marker = M1 + 1.0
    np.save(files[0], marker)
    np.testing.assert_array_equal(dtw_mt_matrix(trajs, cache_dir=tmp_path, progress=False), marker)
    # a changed input (one coordinate) misses and computes afresh
    t0 = trajs[0]
    pos = t0.positions.copy()
    pos[0, 0] += 1e-6
    changed = [Trajectory(t0.gripper, pos, t0.orientations), *trajs[1:]]
    M2 = dtw_mt_matrix(changed, cache_dir=tmp_path, progress=False)
    assert len(list(tmp_path.iterdir())) == 2
    assert not np.array_equal(M2, marker)
    np.testing.assert_array_equal(M2[1:, 1:], M1[1:, 1:])
    # order matters too
    assert len({p.name for p in tmp_path.iterdir()}) == 2
    dtw_mt_matrix(trajs[::-1], cache_dir=tmp_path, progress=False)
    assert len(list(tmp_path.iterdir())) == 3


def test_cache_dir_from_env(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("DME_CACHE_DIR", str(tmp_path))
    assert default_cache_dir() == tmp_path / "dtw"
    rng = np.random.default_rng(7)
    dtw_mt_matrix([random_trajectory(rng, 3) for _ in range(3)], progress=False)
    assert len(list((tmp_path / "dtw").iterdir())) == 1
    monkeypatch.delenv("DME_CACHE_DIR")
    assert default_cache_dir() == Path.home() / ".cache" / "dme" / "dtw"


def test_dtw_mt_reference_scalar() -> None:
    rng = np.random.default_rng(8)
    a, b = random_trajectory(rng, 3), random_trajectory(rng, 4)
    assert dtw_mt_reference(a, b) == pytest.approx(dtw_mt(a, b), rel=1e-12)


def test_matrix_in_many_small_blocks(monkeypatch: pytest.MonkeyPatch) -> None:
    import dme.dtw_mt as module

    rng = np.random.default_rng(9)
    trajs = [random_trajectory(rng, int(rng.integers(1, 6))) for _ in range(11)]
    whole = dtw_mt_matrix(trajs, use_cache=False, progress=False)
    cross = dtw_mt_cross(trajs[:4], trajs, use_cache=False, progress=False)
    monkeypatch.setattr(module, "_BLOCK_PAIRS", 7)
    np.testing.assert_array_equal(dtw_mt_matrix(trajs, use_cache=False, progress=False), whole)
    np.testing.assert_array_equal(dtw_mt_cross(trajs[:4], trajs, use_cache=False, progress=False), cross)
    # a vs b equals the matrix entry (i < j) or its mirror; self-distance is 0 up to arccos rounding (~1e-8)
    np.testing.assert_allclose(cross, whole[:4], rtol=1e-12, atol=1e-6)
