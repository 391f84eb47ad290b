"""Artifacts from a user's own demonstrations (docs/library-format.md), with an existing trained model.

    dme build-index --library my_library --checkpoint dme/weights/default --out artifacts/mine
    dme build-index --library my_library --checkpoint artifacts/default --out artifacts/mine   # an artifact's model
    dme build-index --base artifacts/mine --add more_demos [--out artifacts/mine-v2]           # a new version

``--library``: :func:`build_from_library` reads and checks the directory (:mod:`dme.data.user_library`) and runs
the dataset build of :func:`index_builder.builder.build_artifact` on it — no retraining, the same encoding,
embedding, index, DTW-MT matrix and segment database as for any dataset.

``--base --add``: :func:`extend_artifact` publishes a new version of ``base`` with the new demonstrations added.
The base's trajectories, embeddings, ids, DTW-MT entries and segments are kept exactly as they were; the new
trajectories are embedded by the base's own model (``model/`` is copied), the index is rebuilt with the base's
index settings, the DTW-MT matrix gets the new rows and columns only, and the segment database the new parts
(their instructions weighed with the base's vocabulary and idf, so the base's ranking does not move). The
manifest records ``library_version`` (the base's + 1) and ``lineage`` (one record per version: its artifact
version, what was added, from where). Refused with an :class:`ArtifactError`: a demo id already in the base, a
``--checkpoint`` that is not the base's model, a model whose embedding size differs from the base's.

Run the tests: ``pytest tests/index_builder/test_user_library.py``.
"""

from __future__ import annotations

import datetime as dt
import shutil
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import faiss
import numpy as np

from dme.data.dataset import Dataset
from dme.data.types import Trajectory
from dme.data.user_library import load_user_library
from index_builder.artifact import (
    DTW_FILE,
    INDEX_FILE,
    MANIFEST,
    MODEL_DIR,
    SEGMENTS_FILE,
    Artifact,
    ArtifactError,
    ModelLoader,
    default_model_loader,
    load_artifact,
    publish,
    remove_stale_temps,
    sha256_file,
    temp_dir_for,
    write_manifest,
)
from index_builder.builder import (
    BuildConfig,
    build_artifact,
    build_segment_database,
    embed_in_batches,
    library_entries,
    library_part_clouds,
    package_versions,
    pair_queries,
    write_library_dtw,
)
from index_builder.faiss_index import IndexConfig, build_index, recall_at_1
from index_builder.inputs import trajectory_embeddings
from index_builder.library import Library, LibraryEntry


def resolve_checkpoint(path: Path | str) -> Path:
    """The model directory of ``path``: a checkpoint directory as it is, or an artifact's ``model/``."""
    p = Path(path)
    if not p.is_dir():
        raise ArtifactError(f"{p}: checkpoint directory does not exist (a `dme train` checkpoint or an artifact)")
    if (p / MANIFEST).is_file() and (p / MODEL_DIR).is_dir():
        return p / MODEL_DIR
    return p


def load_model(ckpt: Path, model_loader: ModelLoader | None) -> Any:
    """Load the model of ``ckpt``; any failure is an :class:`ArtifactError` naming the directory."""
    try:
        return (model_loader or default_model_loader)(ckpt)
    except ArtifactError:
        raise
    except Exception as exc:
        raise ArtifactError(
            f"{ckpt}: not a loadable model checkpoint ({type(exc).__name__}: {exc}); pass a `dme train` "
            "checkpoint directory or an artifact"
        ) from exc


def _source_record(ds: Dataset, library_version: int, artifact_version: str | None = None) -> dict[str, Any]:
    rec = {
        "library_version": library_version,
        "source": ds.extras.get("library_dir", ds.name),
        "dataset": ds.name,
        "content_hash": ds.content_hash,
        "added_demos": sum(not d.expert for d in ds.demos),
        "demo_ids": [d.demo_id for d in ds.demos if not d.expert],
    }
    if artifact_version is not None:
        rec["base_artifact_version"] = artifact_version
    return rec


def _warn(ds: Dataset) -> None:
    for w in ds.extras.get("warnings", []):
        print(f"build-index: warning: {w}", file=sys.stderr)


def build_from_library(
    library_dir: Path | str,
    checkpoint: Path | str,
    out: Path | str,
    config: BuildConfig | None = None,
    model_loader: ModelLoader | None = None,
) -> dict[str, Any]:
    """Build and publish an artifact of the library directory with the model of ``checkpoint`` (a checkpoint
    or an artifact); ``config`` gives the other build settings (index kind, ...). Returns the manifest."""
    ckpt = resolve_checkpoint(checkpoint)
    load_model(ckpt, model_loader)  # a clear error for a directory that holds no model, before any work
    ds = load_user_library(library_dir)
    _warn(ds)
    base = config or BuildConfig(checkpoint=str(ckpt))
    cfg = replace(base, checkpoint=str(ckpt), dataset="user-library", data_path=str(library_dir))
    extra = {"library_version": 1, "lineage": [_source_record(ds, 1)]}
    return build_artifact(cfg, out, model_loader, dataset=ds, manifest_extra=extra)


def _model_files(directory: Path) -> dict[str, str]:
    return {p.relative_to(directory).as_posix(): sha256_file(p) for p in sorted(directory.rglob("*")) if p.is_file()}


def check_same_model(checkpoint: Path, base: Artifact) -> None:
    """Refuse a ``--checkpoint`` whose files differ from the base artifact's ``model/`` (its embeddings came from
    that model: a library embedded by two models cannot be searched with one query embedding)."""
    mine = _model_files(checkpoint)
    prefix = MODEL_DIR + "/"
    theirs = {k[len(prefix) :]: v["sha256"] for k, v in base.manifest["files"].items() if k.startswith(prefix)}
    if mine != theirs:
        differ = sorted(k for k in set(mine) | set(theirs) if mine.get(k) != theirs.get(k))
        raise ArtifactError(
            f"{checkpoint}: not the model of the base artifact {base.path} ({', '.join(differ[:3])} differ); the "
            "base's embeddings were made by its own model — drop --checkpoint to use it, or build a new library "
            "with --library and this checkpoint"
        )


def extend_segment_database(db: Any, ds: Dataset) -> Any:
    """``db`` with the labelled parts of ``ds`` appended (one segment per (object, part), manipulable) and their
    instructions, as tf-idf over ``db``'s vocabulary and idf (words it does not know fall in its ``<unk>``)."""
    from scipy import sparse

    from dme.language_encoder import instruction_text
    from dme.segmentation.grid_features import segment_grid, sparse_grids
    from dme.segmentation.instruction_features import instruction_embeddings, tfidf_matrix
    from dme.segmentation.segment_database import SegmentDatabase
    from dme.segmentation.size import extents_of

    index: dict[tuple[str, str], int] = {}
    points, instructions, texts, names = [], [], [], []
    for pair in ds.pairs:
        assert pair.part is not None  # user libraries always have part clouds
        key = (pair.object_id, pair.part_name or pair.part.name)
        if key not in index:
            index[key] = len(db) + len(points)
            points.append(pair.part.points)
            names.append(f"{key[0]}/{key[1]}")
        instructions.append((index[key], pair.instruction.tokens))
        texts.append(instruction_text(pair.instruction))
    tokens = [t for _, t in instructions]
    new_emb = instruction_embeddings(db.config.language, tokens, texts)
    emb = None if db.instruction_embeddings is None else np.concatenate([db.instruction_embeddings, new_emb])
    extents = None if db.extents is None else np.concatenate([db.extents, extents_of(points)])
    return SegmentDatabase(
        grids=sparse.vstack([db.grids, sparse_grids([segment_grid(p) for p in points])], format="csr"),
        manipulable=np.concatenate([db.manipulable, np.ones(len(points), bool)]),
        instruction_segment=np.concatenate([db.instruction_segment, [s for s, _ in instructions]]).astype(np.int64),
        instruction_vectors=np.concatenate([db.instruction_vectors, tfidf_matrix(db.vocab, db.idf, tokens)]),
        vocab=db.vocab,
        idf=db.idf,
        feature_weights=db.feature_weights,
        config=db.config,
        segment_names=(*db.segment_names, *names),
        instruction_embeddings=emb,
        extents=extents,
        segmentation=db.segmentation,
    )


def extended_dtw(base: np.ndarray, old: list[Trajectory], new: list[Trajectory]) -> np.ndarray:
    """The DTW-MT matrix of ``old + new`` from ``base`` (that of ``old``): only the new entries are computed, in
    the order :func:`dme.dtw_mt.dtw_mt_matrix` computes them ([i, j] = dtw_mt(t_i, t_j) for i < j, mirrored)."""
    from dme.dtw_mt import dtw_mt_cross, dtw_mt_matrix

    n, m = len(old), len(new)
    out = np.zeros((n + m, n + m), np.float32)
    out[:n, :n] = base
    cross = dtw_mt_cross(old, new, use_cache=False).astype(np.float32)
    out[:n, n:] = cross
    out[n:, :n] = cross.T
    out[n:, n:] = dtw_mt_matrix(new, use_cache=False).astype(np.float32)
    return out


def _part_points(lib: Library, ds: Dataset, new_entries: list[LibraryEntry]) -> tuple[list[np.ndarray], list[int]]:
    """The base's stored part clouds (none: every base row −1) followed by the new parts' (pose refinement)."""
    old: list[np.ndarray] = []
    of_row = [-1] * len(lib)
    if lib.part_points is not None and lib.part_offsets is not None and lib.part_of_row is not None:
        off = lib.part_offsets
        old = [lib.part_points[int(off[k]) : int(off[k + 1])] for k in range(len(off) - 1)]
        of_row = [int(k) for k in lib.part_of_row]
    new, new_of_row = library_part_clouds(ds, new_entries)
    return old + new, of_row + [k + len(old) if k >= 0 else -1 for k in new_of_row]


def extend_artifact(
    base_path: Path | str,
    library_dir: Path | str,
    out: Path | str | None = None,
    checkpoint: Path | str | None = None,
    model_loader: ModelLoader | None = None,
    dtw_matrix_max: int = BuildConfig.dtw_matrix_max,
) -> dict[str, Any]:
    """Publish ``base`` plus the demonstrations of ``library_dir`` at ``out`` (default: over ``base``, atomically;
    see the module docstring). Returns the new manifest."""
    t0 = time.perf_counter()
    out = Path(out if out is not None else base_path)
    base = load_artifact(base_path, model_loader)  # verified: a corrupt base is refused before any work
    if checkpoint is not None:
        check_same_model(resolve_checkpoint(checkpoint), base)
    ds = load_user_library(library_dir)
    _warn(ds)
    _, new_entries = library_entries(ds)
    taken = {e.demo_id for e in base.library.entries}
    dup = [e.demo_id for e in new_entries if e.demo_id in taken]
    if dup:
        raise ArtifactError(
            f"{library_dir}: demo id{'s' if len(dup) > 1 else ''} {', '.join(map(repr, dup[:5]))} already in the base "
            f"artifact {base.path} (version {base.version}); give new demonstrations new ids"
        )
    lib = base.library
    first_id = int(lib.ids.max()) + 1 if len(lib) else 0
    first_pair = max((e.pair_id for e in lib.entries), default=-1) + 1
    entries = [
        LibraryEntry(first_id + i, e.demo_id, first_pair + e.pair_id, e.object_id, e.part_name, e.instruction)
        for i, e in enumerate(new_entries)
    ]
    new_trajs = [d.trajectory for d in ds.demos if not d.expert]
    from dme.trajectory import encode

    vectors = np.stack([encode(t) for t in new_trajs])
    embeddings = embed_in_batches(lambda v: trajectory_embeddings(base.model, v), vectors, 1024, "embed")
    if embeddings.shape[1] != lib.embeddings.shape[1]:
        raise ArtifactError(
            f"{base.path}: the model embeds into {embeddings.shape[1]} dimensions, the base library has "
            f"{lib.embeddings.shape[1]}; rebuild the library with --library"
        )
    old_trajs = [lib.raw_trajectory(r) for r in range(len(lib))]
    clouds, of_row = _part_points(lib, ds, new_entries)
    library = Library.from_trajectories(
        old_trajs + new_trajs,
        np.concatenate([lib.vectors, vectors]),
        np.concatenate([lib.embeddings, embeddings]),
        [*lib.entries, *entries],
        clouds,
        of_row,
    )
    manifest0 = base.manifest
    index_config = IndexConfig(**manifest0["config"]["index"])
    print(f"build-index: {len(lib)} + {len(entries)} trajectories ({index_config.kind})", file=sys.stderr)
    index = build_index(library.embeddings, library.ids, index_config)
    recall = 1.0
    if index_config.kind != "flat":
        exact = build_index(library.embeddings, library.ids, IndexConfig("flat"))
        recall = recall_at_1(index, exact, pair_queries(base.model, ds))
    version = int(manifest0.get("library_version", 1)) + 1
    lineage = list(manifest0.get("lineage") or [{"library_version": 1, "dataset": manifest0.get("dataset")}])
    lineage[-1] = {**lineage[-1], "artifact_version": base.version}
    lineage.append(_source_record(ds, version, base.version))
    for stale in remove_stale_temps(out):
        print(f"build-index: removed {stale} (left by a killed build)", file=sys.stderr)
    with temp_dir_for(out) as tmp:
        library.save(tmp)
        faiss.write_index(index, str(tmp / INDEX_FILE))
        shutil.copytree(base.path / MODEL_DIR, tmp / MODEL_DIR)
        has_dtw = False
        if base.dtw is not None and len(library) <= dtw_matrix_max:
            np.save(tmp / DTW_FILE, extended_dtw(base.dtw, old_trajs, new_trajs), allow_pickle=False)
            has_dtw = True
        elif base.dtw is None:
            has_dtw = write_library_dtw(old_trajs + new_trajs, tmp, dtw_matrix_max)
        if base.segments is not None:
            extend_segment_database(base.segments, ds).save(tmp / SEGMENTS_FILE)
            has_segments = True
        else:
            has_segments = build_segment_database(ds, tmp)
        counts = dict(manifest0.get("counts", {}))
        counts.update(
            trajectories=len(library),
            embedding_dim=int(library.embeddings.shape[1]),
            pairs=int(counts.get("pairs", 0)) + len(ds.pairs),
            objects=int(counts.get("objects", 0)) + len(set(ds.folds) - {e.object_id for e in lib.entries}),
        )
        info = {
            "created_utc": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
            "packages": package_versions(),
            "config": manifest0["config"],
            "dataset": manifest0.get("dataset"),
            "counts": counts,
            "index": {"kind": index_config.kind, "ntotal": int(index.ntotal), "recall_at_1_vs_exact": recall},
            "segments": bool(has_segments),
            "dtw_matrix": has_dtw,
            "library_version": version,
            "lineage": lineage,
        }
        manifest = write_manifest(tmp, info)
        publish(tmp, out)
    print(
        f"build-index: published {out} (version {manifest['artifact_version']}, library version {version}, "
        f"{len(library)} trajectories, {time.perf_counter() - t0:.1f} s)",
        file=sys.stderr,
    )
    return manifest
