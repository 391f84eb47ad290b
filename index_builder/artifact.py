"""The published artifact: a directory the service loads whole or not at all.

Layout (every file listed with its size and sha256 in ``manifest.json``, written last)::

    manifest.json      format version, artifact version id, package versions, build config, counts, files
    library.npz/json   the trajectory library (index_builder.library)
    index.faiss        the FAISS index (faiss.write_index)
    model/             a copy of the DME checkpoint directory
    segments.npz       the training-segment database for segment ranking (dme.segmentation.segment_database)
  dtw_mt.npy         optional: DTW-MT between every two library trajectories (row order), for decode=mbr

Publishing (:func:`publish`) writes into a temporary directory beside the target, fsyncs every file and
directory, then swaps it with the existing artifact in one ``renameat2(RENAME_EXCHANGE)`` (Linux) and removes
the old one, so a reader (or a restart after ``kill -9``) sees the old complete artifact or the new complete one —
never a mix. Without the exchange the old one is moved aside first (a moment with no artifact at the target).
Temporary directories (``.<name>.tmp-<hex8>``, ``.<name>.old-<hex8>``) are refused by :func:`verify_artifact`.
A build holds an ``flock`` on its temporary directory (:func:`temp_dir_for`); the next build to the same target
removes the leftovers of killed ones (:func:`remove_stale_temps`: unlocked, older than ``STALE_AFTER_S``).
Loading (:func:`load_artifact`) verifies the manifest first: a missing manifest (partial), a wrong format
version, a missing file or a sha256 mismatch (corruption) raises :class:`ArtifactError` naming the file.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import fcntl
import hashlib
import json
import os
import re
import shutil
import sys
import time
import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import faiss
import numpy as np

from index_builder.faiss_index import IndexConfig, exact_scores, set_search_params
from index_builder.library import Library

ARTIFACT_FORMAT_VERSION = 1
MANIFEST = "manifest.json"
INDEX_FILE = "index.faiss"
MODEL_DIR = "model"
SEGMENTS_FILE = "segments.npz"
DTW_FILE = "dtw_mt.npy"  # optional: (n, n) float32 DTW-MT between library rows (decode=mbr)


TEMP_NAME = re.compile(r"^\..+\.(tmp|old)-[0-9a-f]{8}$")  # new_tmp_dir / publish names: never loadable


class ArtifactError(RuntimeError):
    """An artifact that must not be served; the message names the file and what to do."""


def sha256_file(path: Path, chunk: int = 1 << 20) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk):
            h.update(block)
    return h.hexdigest()


def fsync_path(path: Path) -> None:
    """fsync a file or a directory (directories: so renames and new entries are durable)."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def list_files(root: Path) -> list[str]:
    """Every regular file under ``root`` as a POSIX relative path, sorted, the manifest excluded."""
    return sorted(p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file() and p.name != MANIFEST)


def write_manifest(root: Path, info: dict[str, Any]) -> dict[str, Any]:
    """Hash every file under ``root``, add the file table and the artifact version id, write ``manifest.json``."""
    files = {rel: {"size": (root / rel).stat().st_size, "sha256": sha256_file(root / rel)} for rel in list_files(root)}
    digest = hashlib.sha256(json.dumps(files, sort_keys=True).encode()).hexdigest()
    manifest = {
        "format_version": ARTIFACT_FORMAT_VERSION,
        "artifact_version": f"{info.get('created_utc', '')[:10].replace('-', '')}-{digest[:12]}",
        **info,
        "files": files,
    }
    path = root / MANIFEST
    with open(path, "w") as f:
        json.dump(manifest, f, indent=2, sort_keys=True)
        f.flush()
        os.fsync(f.fileno())
    return manifest


def exchange_paths(a: Path, b: Path) -> bool:
    """Atomically swap two directory entries (Linux ``renameat2(RENAME_EXCHANGE)``); False where unsupported."""
    if not sys.platform.startswith("linux"):
        return False
    fn = getattr(ctypes.CDLL(None, use_errno=True), "renameat2", None)
    if fn is None:
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    at_fdcwd, rename_exchange = -100, 2
    if fn(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP):  # the filesystem cannot exchange
        return False
    raise OSError(err, os.strerror(err), str(a))


def publish(tmp: Path, target: Path) -> None:
    """Atomically move the complete artifact ``tmp`` to ``target`` (same filesystem; see module docstring)."""
    for p in tmp.rglob("*"):
        fsync_path(p)
    fsync_path(tmp)
    parent = target.parent
    old: Path | None = None
    if target.is_symlink():
        # an alias: repoint it atomically at the new directory (kept beside it under a versioned name)
        real = parent / f"{target.name}-{uuid.uuid4().hex[:8]}"
        os.rename(tmp, real)
        link = parent / f".{target.name}.link-{uuid.uuid4().hex[:8]}"
        os.symlink(real.name, link)
        os.replace(link, target)
    elif target.exists() and exchange_paths(tmp, target):
        old = tmp  # one atomic swap: the target is the old or the new artifact at every instant
    else:
        if target.exists():  # no exchange: a short window where the target is missing (the old is kept aside)
            old = parent / f".{target.name}.old-{uuid.uuid4().hex[:8]}"
            os.rename(target, old)
        os.rename(tmp, target)
    fsync_path(parent)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def new_tmp_dir(target: Path) -> Path:
    """A fresh temporary directory beside ``target`` (same filesystem, so the final rename is atomic)."""
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.parent / f".{target.name}.tmp-{uuid.uuid4().hex[:8]}"
    tmp.mkdir()
    return tmp


STALE_AFTER_S = 10.0  # a temporary younger than this may be a build between its mkdir and its lock: kept


@contextlib.contextmanager
def temp_dir_for(target: Path) -> Iterator[Path]:
    """A fresh temporary directory beside ``target``, locked (``flock``) while the block runs so that
    :func:`remove_stale_temps` of a concurrent build leaves it alone; removed if the block raises. The kernel
    drops the lock when the process dies, so a killed build's directory becomes removable."""
    tmp = new_tmp_dir(target)
    fd = os.open(tmp, os.O_RDONLY)
    try:
        with contextlib.suppress(OSError):  # no flock here: the cleaner cannot lock it either, so keeps it
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    finally:
        os.close(fd)


def _unlocked(path: Path) -> int | None:
    """An fd holding the lock of directory ``path``, or None when another process holds it or it cannot be
    locked (then it counts as in use)."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW)
    except OSError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        return None
    return fd


def remove_stale_temps(target: Path | str, min_age_s: float = STALE_AFTER_S) -> list[Path]:
    """Remove what killed builds and publishes of ``target`` left beside it; return the removed paths.

    Only entries named for this target are considered: ``.<name>.tmp-<hex8>`` and ``.<name>.old-<hex8>``
    directories (real directories, never followed through a link) that no live build has locked and that are
    at least ``min_age_s`` old, and ``.<name>.link-<hex8>`` symlinks (the link itself). A ``.old-`` directory is
    kept while ``target`` is missing: a publish killed between its two renames leaves the previous artifact
    only there. Anything else is never touched."""
    target = Path(target)
    parent = target.parent
    name = re.escape(target.name)
    dirs = re.compile(rf"^\.{name}\.(tmp|old)-[0-9a-f]{{8}}$")
    links = re.compile(rf"^\.{name}\.link-[0-9a-f]{{8}}$")
    if not parent.is_dir():
        return []
    target_present = target.exists() or target.is_symlink()
    now = time.time()
    removed: list[Path] = []
    for entry in sorted(parent.iterdir()):
        try:
            st = entry.lstat()
        except FileNotFoundError:
            continue
        if now - st.st_mtime < min_age_s:
            continue
        if links.match(entry.name) and entry.is_symlink():
            entry.unlink(missing_ok=True)
            removed.append(entry)
            continue
        m = dirs.match(entry.name)
        if m is None or entry.is_symlink() or not entry.is_dir():
            continue
        if m.group(1) == "old" and not target_present:
            why = f"{target} is missing, it may hold the previous artifact"
            print(f"build-index: keeping {entry}: {why}", file=sys.stderr)
            continue
        fd = _unlocked(entry)
        if fd is None:  # a live build's
            continue
        try:
            shutil.rmtree(entry)
        finally:
            os.close(fd)
        removed.append(entry)
    return removed


def verify_artifact(root: Path | str) -> dict[str, Any]:
    """Check ``root`` against its manifest; return the manifest or raise :class:`ArtifactError`."""
    root = Path(root)
    if not root.is_dir():
        raise ArtifactError(f"{root}: artifact directory does not exist (build one with `dme build-index`)")
    if TEMP_NAME.match(root.resolve().name):
        raise ArtifactError(
            f"{root}: a temporary directory of a build or a publish (never served); load the published artifact"
        )
    mpath = root / MANIFEST
    if not mpath.is_file():
        raise ArtifactError(f"{mpath}: manifest missing — the artifact is partial or not an artifact; rebuild it")
    try:
        manifest = json.loads(mpath.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ArtifactError(f"{mpath}: unreadable manifest ({exc}); rebuild the artifact") from None
    version = manifest.get("format_version") if isinstance(manifest, dict) else None
    if version != ARTIFACT_FORMAT_VERSION:
        raise ArtifactError(
            f"{mpath}: format version {version!r}, this service reads version {ARTIFACT_FORMAT_VERSION}; "
            "rebuild the artifact with this version's `dme build-index`"
        )
    files = manifest.get("files")
    if not isinstance(files, dict) or not files:
        raise ArtifactError(f"{mpath}: no file table; rebuild the artifact")
    for rel, meta in sorted(files.items()):
        path = root / rel
        if not path.is_file():
            raise ArtifactError(f"{path}: file listed in the manifest is missing; the artifact is partial")
        size = path.stat().st_size
        if size != meta.get("size"):
            raise ArtifactError(f"{path}: size {size} bytes, manifest says {meta.get('size')}; the file is corrupted")
        digest = sha256_file(path)
        if digest != meta.get("sha256"):
            raise ArtifactError(
                f"{path}: sha256 {digest[:16]}… does not match the manifest's {str(meta.get('sha256'))[:16]}…; "
                "the file is corrupted"
            )
    extra = set(list_files(root)) - set(files)
    if extra:
        raise ArtifactError(f"{root / sorted(extra)[0]}: file not in the manifest; the artifact was modified")
    return manifest


ModelLoader = Callable[[Path], Any]


def default_model_loader(path: Path) -> Any:
    from dme.model.checkpoint import load_checkpoint

    return load_checkpoint(path)


def load_segment_database(path: Path) -> Any:
    """The artifact's segment database; a database ranking with the sentence encoder loads the encoder now (once
    per process), so the first scene request does not pay for it."""
    from dme.segmentation.segment_database import SegmentDatabase

    db = SegmentDatabase.load(path)
    if db.config.language != "bow":
        from dme.language_encoder import get_encoder

        get_encoder()
    return db


@dataclass(eq=False)
class Artifact:
    """A verified, fully loaded artifact: what one service generation serves."""

    path: Path
    manifest: dict[str, Any]
    library: Library
    index: faiss.Index
    model: Any
    segments: Any | None = None
    extras: dict[str, Any] = field(default_factory=dict)
    dtw: np.ndarray | None = None  # (n, n) library DTW-MT in row order, when the artifact has one

    @property
    def version(self) -> str:
        return str(self.manifest["artifact_version"])

    @cached_property
    def _row_of_id(self) -> np.ndarray:
        ids = self.library.ids
        table = np.zeros(int(ids.max()) + 1 if len(ids) else 1, np.int64)
        table[ids] = np.arange(len(ids))
        return table

    def search(self, queries: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        """(scores, ids) of the top ``k`` library trajectories per query row (ids −1 past the library size).
        Scores are inner products; approximate indexes are re-scored exactly from the stored embeddings."""
        q = np.ascontiguousarray(queries, np.float32)
        scores, ids = self.index.search(q, k)
        if self.manifest["config"]["index"]["kind"] != "flat":
            scores, ids = exact_scores(self.library.embeddings, self._row_of_id, q, ids)
        return scores, ids


def load_artifact(root: Path | str, model_loader: ModelLoader | None = None) -> Artifact:
    """Verify then load everything; nothing is returned unless every piece loaded."""
    root = Path(root).resolve()
    manifest = verify_artifact(root)
    try:
        library = Library.load(root)
        index = faiss.read_index(str(root / INDEX_FILE))
        set_search_params(index, IndexConfig(**manifest["config"]["index"]))
        model = (model_loader or default_model_loader)(root / MODEL_DIR)
        segments = load_segment_database(root / SEGMENTS_FILE) if (root / SEGMENTS_FILE).exists() else None
        dtw = np.load(root / DTW_FILE, allow_pickle=False) if (root / DTW_FILE).exists() else None
    except ArtifactError:
        raise
    except Exception as exc:  # a file that passed its checksum but does not load: refuse, naming the cause
        raise ArtifactError(f"{root}: artifact verified but failed to load ({type(exc).__name__}: {exc})") from exc
    if index.ntotal != len(library):
        raise ArtifactError(f"{root / INDEX_FILE}: {index.ntotal} vectors but the library has {len(library)}")
    if dtw is not None and dtw.shape != (len(library), len(library)):
        raise ArtifactError(f"{root / DTW_FILE}: shape {dtw.shape}, the library has {len(library)} trajectories")
    return Artifact(path=root, manifest=manifest, library=library, index=index, model=model, segments=segments, dtw=dtw)
