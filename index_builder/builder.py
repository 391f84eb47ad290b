"""Build a servable artifact from a DME checkpoint and a dataset's crowd-demonstration library.

    python -m index_builder --checkpoint runs/ckpt --dataset synthetic --out artifacts/default
    python -m index_builder ... --index ivf --nlist 64 --nprobe 8      # approximate; recall@1 vs exact reported

Steps: load the checkpoint → load the dataset → encode every crowd demonstration (never expert demos) to its
150-d vector → embed with the trajectory branch → FAISS index → library + segment database + model copy →
manifest → atomic publish (:mod:`index_builder.artifact`).
"""

from __future__ import annotations

import datetime as dt
import importlib.metadata
import platform
import shutil
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import faiss
import numpy as np
from tqdm import tqdm

from dme.data.dataset import Dataset
from dme.data.loading import load_dataset
from dme.data.types import DataError
from index_builder.artifact import (
    DTW_FILE,
    INDEX_FILE,
    MODEL_DIR,
    SEGMENTS_FILE,
    ArtifactError,
    ModelLoader,
    default_model_loader,
    publish,
    remove_stale_temps,
    temp_dir_for,
    write_manifest,
)
from index_builder.faiss_index import IndexConfig, build_index, recall_at_1
from index_builder.inputs import part_inputs, trajectory_embeddings
from index_builder.library import Library, LibraryEntry, downsample_part

PACKAGES = ("dme", "numpy", "faiss-cpu", "torch", "open3d", "safetensors")


@dataclass(frozen=True)
class BuildConfig:
    checkpoint: str
    dataset: str = "synthetic"
    data_path: str | None = None
    dataset_options: dict[str, Any] = field(default_factory=dict)
    index: IndexConfig = field(default_factory=IndexConfig)
    batch_size: int = 1024
    segments: bool = True  # build the training-segment database when dme.segmentation provides one
    segments_dataset: str | None = None  # the database's dataset (default options), when not ``dataset``'s own
    # the part ranking's instruction similarity: bow (tf-idf) | minilm (sentence encoder) | both (RankingConfig)
    ranking_language: str = "bow"
    segmentation: dict[str, Any] = field(default_factory=dict)  # SegmentationConfig settings (recorded in the db)
    # settings on top of ``segmentation`` for the scenes the service segments, not the training scenes (e.g. panels:
    # the training world's database has no face-like segment to learn from, the ranking's kind term picks them)
    scene_segmentation: dict[str, Any] = field(default_factory=dict)
    ranking: dict[str, Any] = field(default_factory=dict)  # RankingConfig settings besides the language
    # the library's all-pairs DTW-MT (dtw_mt.npy, float32) for the service's decode=mbr, when the library has at most
    # this many trajectories (n² entries: 5,000 → 100 MB, ~12.5 M pairs); 0 = never
    dtw_matrix_max: int = 5000


DISTRIBUTION_ALIASES = {"open3d": ("open3d-cpu",)}  # the Docker image installs the CPU-only build


def package_versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for name in PACKAGES:
        out[name] = "not installed"
        for dist in (name, *DISTRIBUTION_ALIASES.get(name, ())):
            try:
                out[name] = importlib.metadata.version(dist)
                break
            except importlib.metadata.PackageNotFoundError:
                continue
    return out


def library_entries(ds: Dataset) -> tuple[list[int], list[LibraryEntry]]:
    """Rows of ``ds.demos`` in the library (crowd demos only, dataset order) and their source records."""
    rows = [i for i, d in enumerate(ds.demos) if not d.expert]
    entries = []
    for lib_id, row in enumerate(rows):
        d = ds.demos[row]
        pair = ds.pair_by_id[d.pair_id]
        entries.append(
            LibraryEntry(
                id=lib_id,
                demo_id=d.demo_id,
                pair_id=d.pair_id,
                object_id=pair.object_id,
                part_name=pair.part_name or (pair.part.name if pair.part is not None else None),
                instruction=pair.instruction.text or " ".join(pair.instruction.tokens),
            )
        )
    return rows, entries


def library_part_clouds(ds: Dataset, entries: list[LibraryEntry]) -> tuple[list[np.ndarray], list[int]]:
    """One down-sampled part cloud (part frame) per distinct (object, part) of the library's pairs, and each
    row's index into them (−1 when its pair has no part points): the library's part points, for pose refinement."""
    clouds: list[np.ndarray] = []
    index: dict[tuple[str, str | None], int] = {}
    of_row = []
    for e in entries:
        part = ds.pair_by_id[e.pair_id].part
        if part is None:
            of_row.append(-1)
            continue
        key = (e.object_id, e.part_name)
        if key not in index:
            index[key] = len(clouds)
            clouds.append(downsample_part(part.points))
        of_row.append(index[key])
    return clouds, of_row


def embed_in_batches(fn: Any, x: np.ndarray, batch_size: int, desc: str) -> np.ndarray:
    out = []
    for a in tqdm(range(0, len(x), batch_size), desc=desc, unit="batch", file=sys.stderr, disable=len(x) == 0):
        out.append(np.asarray(fn(x[a : a + batch_size]), np.float32))
    return np.concatenate(out) if out else np.zeros((0, 25), np.float32)


def pair_queries(model: Any, ds: Dataset, limit: int = 2000) -> np.ndarray:
    """Embeddings of the dataset's (part, instruction) pairs: realistic queries for measuring recall@1."""
    pcs, bows = [], []
    for pair in ds.pairs[:limit]:
        if pair.part is None:
            continue
        pc, bow = part_inputs(model, pair.part.points, pair.instruction.tokens)
        pcs.append(pc)
        bows.append(bow)
    if not pcs:
        return np.zeros((0, 25), np.float32)
    return np.asarray(model.embed_pairs(np.stack(pcs), np.stack(bows)), np.float32)


def build_segment_database(
    ds: Dataset,
    tmp: Path,
    language: str = "bow",
    segmentation: dict[str, Any] | None = None,
    ranking_settings: dict[str, Any] | None = None,
    scene_segmentation: dict[str, Any] | None = None,
) -> bool:
    """Write the training-segment database (every object of the dataset) to ``tmp/segments.npz``; ``language`` is
    its instruction similarity (``RankingConfig.language``: with minilm or both the training instructions' sentence
    embeddings are stored in the file, with the encoder's id).

    Uses :func:`dme.segmentation.training_segments.build_segment_database` (labelled parts plus the candidates of
    the training scenes, fitted feature weights); for a dataset without scenes, a database of the
    labelled parts and their instructions only (every segment manipulable, feature weights zero). ``segmentation``
    and ``ranking_settings``: settings of ``SegmentationConfig`` and ``RankingConfig`` (the database records both,
    so the service segments and ranks scenes as its training candidates were); ``scene_segmentation``: settings on
    top of ``segmentation`` that only the service's scenes get (the database records the merged settings)."""
    from dme.language_encoder import instruction_text
    from dme.segmentation.candidates import segmentation_config_from_dict
    from dme.segmentation.ranking_config import RankingConfig
    from dme.segmentation.segment_database import SegmentDatabase
    from dme.segmentation.training_segments import build_segment_database as database_of_scenes

    try:
        seg_config = segmentation_config_from_dict(segmentation or {})
        scene_config = segmentation_config_from_dict({**(segmentation or {}), **(scene_segmentation or {})})
        rank_config = RankingConfig(**{**(ranking_settings or {}), "language": language})
    except (TypeError, ValueError) as exc:
        raise ArtifactError(f"segmentation/ranking settings: {exc}") from None
    if ds.scenes:
        db = database_of_scenes(ds, set(ds.folds), rank_config, seg_config)
    else:
        index: dict[tuple[str, str], int] = {}
        points, instructions, texts = [], [], []
        for pair in ds.pairs:
            if pair.part is None:
                continue
            key = (pair.object_id, pair.part_name or pair.part.name)
            if key not in index:
                index[key] = len(points)
                points.append(pair.part.points)
            instructions.append((index[key], pair.instruction.tokens))
            texts.append(instruction_text(pair.instruction))  # word order kept (tokens may be a bag)
        if not points:
            print("build-index: dataset has no part point clouds; no segment database", file=sys.stderr)
            return False
        names = [f"{o}/{p}" for o, p in index]
        db = SegmentDatabase.from_segments(points, [True] * len(points), instructions, rank_config, names, texts)
    db.segmentation = scene_config  # the service segments scenes with the settings asked for
    print(f"build-index: segment database with {len(db)} segments (language {language})", file=sys.stderr)
    db.save(tmp / SEGMENTS_FILE)
    return True


def segments_source(config: BuildConfig, ds: Dataset) -> Dataset:
    """The dataset whose labelled scenes make the segment database: ``config.segments_dataset`` when set (loaded by
    name with default options), else the library's own ``ds``."""
    if config.segments_dataset is None or config.segments_dataset == config.dataset:
        return ds
    print(f"build-index: segment database from dataset {config.segments_dataset!r}", file=sys.stderr)
    try:
        return load_dataset(config.segments_dataset)
    except (DataError, OSError) as exc:
        raise ArtifactError(f"--segments-dataset {config.segments_dataset!r}: {exc}") from None


def write_library_dtw(trajs: list[Any], tmp: Path, max_n: int) -> bool:
    """``dtw_mt.npy``: DTW-MT between every two library trajectories (library row order, float32), for the
    service's minimum-Bayes-risk decoding; skipped (False) for a library of more than ``max_n``."""
    if not 0 < len(trajs) <= max_n:
        print(
            f"build-index: no DTW-MT matrix ({len(trajs)} trajectories, limit {max_n}): no decode=mbr", file=sys.stderr
        )
        return False
    from dme.dtw_mt import dtw_mt_matrix

    t0 = time.perf_counter()
    matrix = dtw_mt_matrix(trajs, use_cache=False).astype(np.float32)
    np.save(tmp / DTW_FILE, matrix, allow_pickle=False)
    print(
        f"build-index: DTW-MT matrix {matrix.shape[0]}×{matrix.shape[1]} in {time.perf_counter() - t0:.1f} s",
        file=sys.stderr,
    )
    return True


def build_artifact(
    config: BuildConfig,
    out: Path | str,
    model_loader: ModelLoader | None = None,
    dataset: Dataset | None = None,
    manifest_extra: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Build and atomically publish an artifact at ``out``; returns its manifest. ``dataset`` (already loaded)
    replaces loading ``config.dataset`` by name; ``manifest_extra``: more manifest fields (a user library's
    ``library_version`` and ``lineage``, :mod:`index_builder.user_library`)."""
    out = Path(out)
    t0 = time.perf_counter()
    ckpt = Path(config.checkpoint)
    if not ckpt.is_dir():
        raise ArtifactError(f"{ckpt}: checkpoint directory does not exist (train one with `dme train`)")
    for stale in remove_stale_temps(out):
        print(f"build-index: removed {stale} (left by a killed build)", file=sys.stderr)
    print(f"build-index: loading checkpoint {ckpt}", file=sys.stderr)
    model = (model_loader or default_model_loader)(ckpt)
    if dataset is None:
        print(f"build-index: loading dataset {config.dataset!r}", file=sys.stderr)
        ds = load_dataset(config.dataset, config.data_path, **config.dataset_options)
    else:
        ds = dataset
    rows, entries = library_entries(ds)
    if not rows:
        raise ArtifactError(f"dataset {config.dataset!r} has no crowd demonstrations to index")
    trajs = [ds.demos[r].trajectory for r in rows]

    from dme.trajectory import encode

    vectors = np.stack([encode(t) for t in tqdm(trajs, desc="encode", unit="traj", file=sys.stderr)])
    embeddings = embed_in_batches(lambda v: trajectory_embeddings(model, v), vectors, config.batch_size, "embed")
    clouds, part_of_row = library_part_clouds(ds, entries)
    library = Library.from_trajectories(trajs, vectors, embeddings, entries, clouds, part_of_row)
    print(f"build-index: indexing {len(library)} trajectories ({config.index.kind})", file=sys.stderr)
    index = build_index(embeddings, library.ids, config.index)

    recall = 1.0
    if config.index.kind != "flat":
        exact = build_index(embeddings, library.ids, IndexConfig("flat"))
        queries = pair_queries(model, ds)
        recall = recall_at_1(index, exact, queries)
        print(f"build-index: recall@1 vs exact over {len(queries)} pair queries: {recall:.4f}", file=sys.stderr)

    with temp_dir_for(out) as tmp:
        library.save(tmp)
        faiss.write_index(index, str(tmp / INDEX_FILE))
        shutil.copytree(ckpt, tmp / MODEL_DIR)
        # The DTW-MT matrix (a numba kernel that releases the GIL) runs beside the segment database (segmenting
        # the training scenes): the two longest steps of a build overlap on a 2-core machine.
        with ThreadPoolExecutor(max_workers=1, thread_name_prefix="dtw-mt") as pool:
            dtw_job = pool.submit(write_library_dtw, trajs, tmp, config.dtw_matrix_max)
            has_segments = config.segments and build_segment_database(
                segments_source(config, ds), tmp, config.ranking_language, config.segmentation, config.ranking,
                config.scene_segmentation,
            )  # fmt: skip
            has_dtw = dtw_job.result()
        cfg = asdict(config)
        cfg["index"] = config.index.to_json()
        info = {
            "created_utc": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
            "packages": package_versions(),
            "config": cfg,
            "dataset": {**ds.summary(), "content_hash": ds.content_hash},
            "counts": {
                "trajectories": len(library),
                "embedding_dim": int(embeddings.shape[1]),
                "pairs": len(ds.pairs),
                "objects": len(ds.folds),
            },
            "index": {"kind": config.index.kind, "ntotal": int(index.ntotal), "recall_at_1_vs_exact": recall},
            "segments": bool(has_segments),
            "dtw_matrix": has_dtw,
            **(manifest_extra or {}),
        }
        print("build-index: hashing files and writing manifest", file=sys.stderr)
        manifest = write_manifest(tmp, info)
        publish(tmp, out)
    print(
        f"build-index: published {out} (version {manifest['artifact_version']}, {len(library)} trajectories, "
        f"{time.perf_counter() - t0:.1f} s)",
        file=sys.stderr,
    )
    return manifest
