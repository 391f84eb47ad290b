"""DTW-MT, the trajectory distance of Robobarista and DME (docs/method.md §1): the loss Δ and the evaluation metric.

Per-waypoint cost ``c(a,b) = w(a)·w(b)·(d_T/α_T + d_R/α_R)·(1 + β·[g_a ≠ g_b])`` with ``w(x) = exp(−γ‖p_x‖)``,
``d_R = 2·arccos(min(1, |⟨q̂_a, q̂_b⟩|))``; plain DTW (steps diagonal/up/left, no window, standard recursion on
the first row and column); value ``D(n,m) / |path|`` with the path backtracked from (n,m), preferring the
diagonal, then (i−1,j), then (i,j−1) on ties. Inputs are the *interpolated* trajectories
(:func:`dme.trajectory.interpolate` is applied here unless ``interpolated=True``).

The all-pairs matrix runs a numba kernel (``parallel=True``, ``cache=True``) over a flattened padded batch and
is cached on disk (``$DME_CACHE_DIR`` or ``~/.cache/dme/dtw``), keyed by the sha256 of the inputs.

Run the tests: ``pytest tests/test_dtw_mt.py``; the benchmark: ``python benchmarks/bench_dtw_mt.py``.
"""

from __future__ import annotations

import hashlib
import math
import os
import sys
import tempfile
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numba
import numpy as np
from tqdm import tqdm

from dme.data.types import Trajectory
from dme.trajectory import interpolate

ALPHA_T = 0.0075  # m
ALPHA_R = math.radians(3.75)  # rad
BETA = 1.0
GAMMA = 4.0  # 1/m
CODE_VERSION = "dtw_mt-1"  # bump when the numbers this module produces change (invalidates the cache)
_BLOCK_PAIRS = 20_000  # pairs per kernel call (progress granularity)


# --------------------------------------------------------------------------------------------------------------
# slow, obvious reference (pure Python loops)


def _reference_cost(
    ga: int, pa: Sequence[float], qa: Sequence[float], gb: int, pb: Sequence[float], qb: Sequence[float]
) -> float:
    wa = math.exp(-GAMMA * math.sqrt(sum(x * x for x in pa)))
    wb = math.exp(-GAMMA * math.sqrt(sum(x * x for x in pb)))
    d_t = math.sqrt(sum((x - y) ** 2 for x, y in zip(pa, pb, strict=True)))
    na = math.sqrt(sum(x * x for x in qa))
    nb = math.sqrt(sum(x * x for x in qb))
    dot = abs(sum(x * y for x, y in zip(qa, qb, strict=True))) / (na * nb)
    d_r = 2.0 * math.acos(min(1.0, dot))
    return wa * wb * (d_t / ALPHA_T + d_r / ALPHA_R) * (1.0 + BETA * (1.0 if ga != gb else 0.0))


def dtw_mt_reference_with_path_length(a: Trajectory, b: Trajectory, interpolated: bool = False) -> tuple[float, int]:
    """Slow reference of :func:`dtw_mt_with_path_length`: plain Python lists and loops."""
    if not interpolated:
        a, b = interpolate(a), interpolate(b)
    A = [(int(g), p.tolist(), q.tolist()) for g, p, q in zip(a.gripper, a.positions, a.orientations, strict=True)]
    B = [(int(g), p.tolist(), q.tolist()) for g, p, q in zip(b.gripper, b.positions, b.orientations, strict=True)]
    n, m = len(A), len(B)
    D = [[0.0] * m for _ in range(n)]
    for i in range(n):
        for j in range(m):
            c = _reference_cost(*A[i], *B[j])
            if i == 0 and j == 0:
                D[i][j] = c
            elif i == 0:
                D[i][j] = D[i][j - 1] + c
            elif j == 0:
                D[i][j] = D[i - 1][j] + c
            else:
                D[i][j] = min(D[i - 1][j - 1], D[i - 1][j], D[i][j - 1]) + c
    i, j, length = n - 1, m - 1, 1
    while (i, j) != (0, 0):
        if i == 0:
            j -= 1
        elif j == 0:
            i -= 1
        else:
            options = [(D[i - 1][j - 1], i - 1, j - 1), (D[i - 1][j], i - 1, j), (D[i][j - 1], i, j - 1)]
            best = options[0]
            for o in options[1:]:
                if o[0] < best[0]:  # strict: earlier options win ties
                    best = o
            _, i, j = best
        length += 1
    return D[n - 1][m - 1] / length, length


def dtw_mt_reference(a: Trajectory, b: Trajectory, interpolated: bool = False) -> float:
    """Slow, obvious DTW-MT (pure Python) — the parity reference of :func:`dtw_mt`."""
    return dtw_mt_reference_with_path_length(a, b, interpolated)[0]


# --------------------------------------------------------------------------------------------------------------
# numba kernels over a flattened padded batch


@dataclass(frozen=True)
class _Batch:
    """Interpolated trajectories padded to a common length: gripper (N,L) int8, pos (N,L,3), quat (N,L,4),
    qnorm (N,L) = ‖q‖, weight (N,L) = exp(−γ‖p‖), lengths (N,). Norms and weights are computed with the same
    operation order as the pure-Python reference, so both give bit-identical costs."""

    gripper: np.ndarray
    pos: np.ndarray
    quat: np.ndarray
    qnorm: np.ndarray
    weight: np.ndarray
    lengths: np.ndarray


def _batch(trajs: Sequence[Trajectory], interpolated: bool) -> _Batch:
    inter = list(trajs) if interpolated else [interpolate(t) for t in trajs]
    N = len(inter)
    L = max((len(t) for t in inter), default=1)
    g = np.zeros((N, L), np.int8)
    p = np.zeros((N, L, 3))
    q = np.zeros((N, L, 4))
    q[:, :, 3] = 1.0
    lengths = np.zeros(N, np.int64)
    for k, t in enumerate(inter):
        n = len(t)
        lengths[k] = n
        g[k, :n] = t.gripper
        p[k, :n] = t.positions
        q[k, :n] = t.orientations
    qn = np.sqrt(((q[..., 0] * q[..., 0] + q[..., 1] * q[..., 1]) + q[..., 2] * q[..., 2]) + q[..., 3] * q[..., 3])
    r = np.sqrt((p[..., 0] * p[..., 0] + p[..., 1] * p[..., 1]) + p[..., 2] * p[..., 2])
    w = np.array([math.exp(-GAMMA * x) for x in r.reshape(-1).tolist()]).reshape(r.shape)  # libm exp, as math.exp
    return _Batch(g, p, q, qn, w, lengths)


@numba.njit(cache=True, nogil=True)
def _dtw_pair(
    ga: np.ndarray,
    pa: np.ndarray,
    qa: np.ndarray,
    na: np.ndarray,
    wa: np.ndarray,
    n: int,
    gb: np.ndarray,
    pb: np.ndarray,
    qb: np.ndarray,
    nb: np.ndarray,
    wb: np.ndarray,
    m: int,
    D: np.ndarray,
    alpha_t: float,
    alpha_r: float,
    beta: float,
) -> tuple[float, int]:
    for i in range(n):
        for j in range(m):
            dx = pa[i, 0] - pb[j, 0]
            dy = pa[i, 1] - pb[j, 1]
            dz = pa[i, 2] - pb[j, 2]
            d_t = math.sqrt(dx * dx + dy * dy + dz * dz)
            dot = abs(qa[i, 0] * qb[j, 0] + qa[i, 1] * qb[j, 1] + qa[i, 2] * qb[j, 2] + qa[i, 3] * qb[j, 3])
            dot = dot / (na[i] * nb[j])
            d_r = 2.0 * math.acos(min(1.0, dot))
            c = wa[i] * wb[j] * (d_t / alpha_t + d_r / alpha_r)
            if ga[i] != gb[j]:
                c *= 1.0 + beta
            if i == 0:
                D[i, j] = c if j == 0 else D[i, j - 1] + c
            elif j == 0:
                D[i, j] = D[i - 1, j] + c
            else:
                best = D[i - 1, j - 1]
                if D[i - 1, j] < best:
                    best = D[i - 1, j]
                if D[i, j - 1] < best:
                    best = D[i, j - 1]
                D[i, j] = best + c
    i = n - 1
    j = m - 1
    length = 1
    while i > 0 or j > 0:
        if i == 0:
            j -= 1
        elif j == 0:
            i -= 1
        else:
            d = D[i - 1, j - 1]
            u = D[i - 1, j]
            left = D[i, j - 1]
            if d <= u and d <= left:
                i -= 1
                j -= 1
            elif u <= left:
                i -= 1
            else:
                j -= 1
        length += 1
    return D[n - 1, m - 1] / length, length


@numba.njit(cache=True, parallel=True, nogil=True)  # nogil: a build runs it beside other work
def _dtw_pairs(
    ia: np.ndarray,
    ib: np.ndarray,
    ga: np.ndarray,
    pa: np.ndarray,
    qa: np.ndarray,
    na: np.ndarray,
    wa: np.ndarray,
    la: np.ndarray,
    gb: np.ndarray,
    pb: np.ndarray,
    qb: np.ndarray,
    nb: np.ndarray,
    wb: np.ndarray,
    lb: np.ndarray,
    alpha_t: float,
    alpha_r: float,
    beta: float,
    n_chunks: int,
) -> tuple[np.ndarray, np.ndarray]:
    """DTW-MT of the pairs (batch_a[ia[k]], batch_b[ib[k]]); one DP buffer per chunk of pairs."""
    P = ia.shape[0]
    values = np.empty(P, np.float64)
    lengths = np.empty(P, np.int64)
    chunk = (P + n_chunks - 1) // n_chunks
    La = ga.shape[1]
    Lb = gb.shape[1]
    for c in numba.prange(n_chunks):
        D = np.empty((La, Lb), np.float64)
        for k in range(c * chunk, min(P, (c + 1) * chunk)):
            a = ia[k]
            b = ib[k]
            v, n = _dtw_pair(
                ga[a],
                pa[a],
                qa[a],
                na[a],
                wa[a],
                la[a],
                gb[b],
                pb[b],
                qb[b],
                nb[b],
                wb[b],
                lb[b],
                D,
                alpha_t,
                alpha_r,
                beta,
            )
            values[k] = v
            lengths[k] = n
    return values, lengths


def _upper_triangle_blocks(n: int) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """Pairs (i, j), i < j, in row order, in blocks of about _BLOCK_PAIRS (never all at once in memory)."""
    i = 0
    while i < n - 1:
        rows, count = [], 0
        while i < n - 1 and count < _BLOCK_PAIRS:
            rows.append(i)
            count += n - 1 - i
            i += 1
        ia = np.concatenate([np.full(n - 1 - r, r, np.int64) for r in rows])
        ib = np.concatenate([np.arange(r + 1, n, dtype=np.int64) for r in rows])
        yield ia, ib


def _grid_blocks(n_a: int, n_b: int) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    total = n_a * n_b
    for s in range(0, total, _BLOCK_PAIRS):
        ia, ib = np.divmod(np.arange(s, min(total, s + _BLOCK_PAIRS), dtype=np.int64), n_b)
        yield ia, ib


def _run_pairs(
    A: _Batch,
    B: _Batch,
    blocks: Iterator[tuple[np.ndarray, np.ndarray]],
    total: int,
    out: np.ndarray,
    symmetric: bool,
    progress: bool,
    desc: str,
) -> None:
    """Fill ``out[ia, ib]`` (and ``out[ib, ia]`` when symmetric) block by block, with a progress bar."""
    n_threads = numba.get_num_threads()
    with tqdm(total=total, desc=desc, unit="pair", disable=not progress, file=sys.stderr, mininterval=1.0) as bar:
        for ia, ib in blocks:
            values, _ = _dtw_pairs(
                ia, ib,
                A.gripper, A.pos, A.quat, A.qnorm, A.weight, A.lengths,
                B.gripper, B.pos, B.quat, B.qnorm, B.weight, B.lengths,
                ALPHA_T, ALPHA_R, BETA, max(1, min(len(ia), 8 * n_threads)),
            )  # fmt: skip
            out[ia, ib] = values
            if symmetric:
                out[ib, ia] = values
            bar.update(len(ia))


# --------------------------------------------------------------------------------------------------------------
# public API


def dtw_mt_with_path_length(a: Trajectory, b: Trajectory, interpolated: bool = False) -> tuple[float, int]:
    """DTW-MT of a vs b and the number of cells on the optimal warping path."""
    A, B = _batch([a], interpolated), _batch([b], interpolated)
    D = np.empty((A.gripper.shape[1], B.gripper.shape[1]))
    v, n = _dtw_pair(
        A.gripper[0], A.pos[0], A.quat[0], A.qnorm[0], A.weight[0], int(A.lengths[0]),
        B.gripper[0], B.pos[0], B.quat[0], B.qnorm[0], B.weight[0], int(B.lengths[0]),
        D, ALPHA_T, ALPHA_R, BETA,
    )  # fmt: skip
    return float(v), int(n)


def dtw_mt(a: Trajectory, b: Trajectory, interpolated: bool = False) -> float:
    """DTW-MT of a vs b (raw trajectories unless ``interpolated``)."""
    return dtw_mt_with_path_length(a, b, interpolated)[0]


def default_cache_dir() -> Path:
    """``$DME_CACHE_DIR`` (its ``dtw`` subfolder) if set, else ``~/.cache/dme/dtw``."""
    env = os.environ.get("DME_CACHE_DIR")
    return Path(env) / "dtw" if env else Path.home() / ".cache" / "dme" / "dtw"


def cache_key(kind: str, *groups: Sequence[Trajectory], interpolated: bool = False) -> str:
    """sha256 over the kind, the code version, the constants and every trajectory's fingerprint."""
    h = hashlib.sha256()
    h.update(f"{kind}|{CODE_VERSION}|{ALPHA_T!r}|{ALPHA_R!r}|{BETA!r}|{GAMMA!r}|interp={interpolated}".encode())
    for group in groups:
        h.update(f"|group:{len(group)}".encode())
        for t in group:
            fp = t.fingerprint()
            h.update(len(t).to_bytes(8, "little") + len(fp).to_bytes(8, "little") + fp)
    return h.hexdigest()


def _load_cached(path: Path, shape: tuple[int, int]) -> np.ndarray | None:
    if not path.is_file():
        return None
    try:
        arr = np.load(path, allow_pickle=False)
    except (OSError, ValueError):
        return None
    return arr if arr.shape == shape and arr.dtype == np.float64 else None


def _save_atomic(path: Path, arr: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            np.save(f, arr, allow_pickle=False)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _resolve_cache(cache_dir: str | Path | None, use_cache: bool) -> Path | None:
    if not use_cache:
        return None
    return Path(cache_dir) if cache_dir is not None else default_cache_dir()


def dtw_mt_matrix(
    trajs: Sequence[Trajectory],
    cache_dir: str | Path | None = None,
    progress: bool = True,
    interpolated: bool = False,
    use_cache: bool = True,
) -> np.ndarray:
    """All-pairs DTW-MT (n, n) float64: entry [i, j] = [j, i] = dtw_mt(trajs[i], trajs[j]) for i < j, diagonal 0.

    Cached as ``<cache_dir>/matrix-<sha256>.npy`` (``cache_dir`` default: :func:`default_cache_dir`);
    ``use_cache=False`` neither reads nor writes the cache.
    """
    n = len(trajs)
    directory = _resolve_cache(cache_dir, use_cache)
    path = directory / f"matrix-{cache_key('matrix', trajs, interpolated=interpolated)}.npy" if directory else None
    if path is not None and (hit := _load_cached(path, (n, n))) is not None:
        return hit
    out = np.zeros((n, n), np.float64)
    if n > 1:
        batch = _batch(trajs, interpolated)
        total = n * (n - 1) // 2
        _run_pairs(batch, batch, _upper_triangle_blocks(n), total, out, True, progress, "DTW-MT matrix")
    if path is not None:
        _save_atomic(path, out)
    return out


def dtw_mt_cross(
    A: Sequence[Trajectory],
    B: Sequence[Trajectory],
    cache_dir: str | Path | None = None,
    progress: bool = True,
    interpolated: bool = False,
    use_cache: bool = True,
) -> np.ndarray:
    """(len(A), len(B)) float64 with entry [i, j] = dtw_mt(A[i], B[j]) (e.g. targets vs a trajectory pool)."""
    shape = (len(A), len(B))
    directory = _resolve_cache(cache_dir, use_cache)
    path = directory / f"cross-{cache_key('cross', A, B, interpolated=interpolated)}.npy" if directory else None
    if path is not None and (hit := _load_cached(path, shape)) is not None:
        return hit
    out = np.zeros(shape, np.float64)
    if shape[0] and shape[1]:
        blocks = _grid_blocks(*shape)
        A_, B_ = _batch(A, interpolated), _batch(B, interpolated)
        _run_pairs(A_, B_, blocks, shape[0] * shape[1], out, False, progress, "DTW-MT cross")
    if path is not None:
        _save_atomic(path, out)
    return out
