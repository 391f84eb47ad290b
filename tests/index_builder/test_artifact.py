"""Index builder: build, publish atomically, read back bit-identically, refuse broken artifacts.

pytest tests/index_builder
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from dme.trajectory import encode
from index_builder.artifact import MANIFEST, ArtifactError, load_artifact, verify_artifact
from index_builder.builder import BuildConfig, build_artifact
from index_builder.faiss_index import IndexConfig, build_index, recall_at_1
from index_builder.library import Library
from index_builder.testing import LinearModel, load_linear_model, tiny_dataset


@pytest.fixture()
def ckpt(tmp_path: Path) -> Path:
    return LinearModel(seed=3).save(tmp_path / "ckpt")


def build(ckpt: Path, out: Path, **kw: object) -> dict:
    ds = tiny_dataset(**kw)  # type: ignore[arg-type]
    return build_artifact(BuildConfig(str(ckpt), segments=False), out, load_linear_model, dataset=ds)


def test_library_holds_crowd_demos_only_with_exact_embeddings(ckpt: Path, tmp_path: Path) -> None:
    ds = tiny_dataset()
    out = tmp_path / "art"
    manifest = build(ckpt, out)
    art = load_artifact(out, load_linear_model)
    crowd = [d for d in ds.demos if not d.expert]
    assert manifest["counts"]["trajectories"] == len(crowd) == len(art.library) == art.index.ntotal
    assert [e.demo_id for e in art.library.entries] == [d.demo_id for d in crowd]
    assert not any(e.demo_id.startswith("expert") for e in art.library.entries)
    ref = LinearModel(seed=3).embed_trajectories(np.stack([encode(d.trajectory) for d in crowd]))
    np.testing.assert_array_equal(art.library.embeddings, ref)
    # the exact index agrees with brute-force inner products
    q = ref[:5]
    scores, ids = art.search(q, 3)
    brute = q @ ref.T
    np.testing.assert_array_equal(ids, np.argsort(-brute, axis=1)[:, :3])
    np.testing.assert_allclose(scores, np.sort(brute, axis=1)[:, ::-1][:, :3], rtol=1e-5)
    # raw waypoints round trip
    for row in (0, 7):
        t = art.library.raw_trajectory(row)
        np.testing.assert_array_equal(t.positions, crowd[row].trajectory.positions)
        np.testing.assert_array_equal(t.gripper, crowd[row].trajectory.gripper)


def test_library_round_trip_is_bit_identical(ckpt: Path, tmp_path: Path) -> None:
    out = tmp_path / "art"
    build(ckpt, out)
    a = Library.load(out)
    b = tmp_path / "copy"
    b.mkdir()
    a.save(b)
    for name in ("library.npz", "library.json"):
        assert (out / name).read_bytes() == (b / name).read_bytes()


def test_manifest_describes_the_build(ckpt: Path, tmp_path: Path) -> None:
    m = build(ckpt, tmp_path / "art")
    assert m["format_version"] == 1
    assert m["artifact_version"]
    assert {"library.npz", "library.json", "index.faiss", "model/linear_model.json"} <= set(m["files"])
    assert m["packages"]["numpy"] == np.__version__
    assert m["config"]["index"]["kind"] == "flat"
    assert m["dataset"]["content_hash"] == tiny_dataset().content_hash


def _corrupt(path: Path) -> None:
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))


@pytest.mark.parametrize(
    ("damage", "needle"),
    [
        (lambda d: (d / MANIFEST).unlink(), "manifest missing"),
        (lambda d: (d / "index.faiss").unlink(), "index.faiss: file listed in the manifest is missing"),
        (lambda d: _corrupt(d / "library.npz"), "library.npz: sha256"),
        (lambda d: (d / "library.json").write_text("{}"), "library.json: size"),
        (lambda d: (d / "stray.bin").write_bytes(b"x"), "stray.bin: file not in the manifest"),
        (
            lambda d: (d / MANIFEST).write_text(
                json.dumps({**json.loads((d / MANIFEST).read_text()), "format_version": 99})
            ),
            "format version 99",
        ),
        (lambda d: (d / MANIFEST).write_text("{not json"), "unreadable manifest"),
    ],
)
def test_broken_artifacts_are_refused_naming_the_file(ckpt: Path, tmp_path: Path, damage, needle: str) -> None:
    out = tmp_path / "art"
    build(ckpt, out)
    damage(out)
    with pytest.raises(ArtifactError, match=needle.replace("(", r"\(")):
        load_artifact(out, load_linear_model)


def test_missing_directory_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ArtifactError, match="does not exist"):
        verify_artifact(tmp_path / "nothing")


def test_republish_replaces_atomically_and_leaves_no_temporaries(ckpt: Path, tmp_path: Path) -> None:
    out = tmp_path / "art"
    m1 = build(ckpt, out, seed=0)
    m2 = build(ckpt, out, seed=1)
    assert m1["artifact_version"] != m2["artifact_version"]
    assert verify_artifact(out)["artifact_version"] == m2["artifact_version"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["art", "ckpt"]


def test_failed_build_keeps_the_previous_artifact(ckpt: Path, tmp_path: Path, monkeypatch) -> None:
    out = tmp_path / "art"
    m1 = build(ckpt, out)

    def boom(*_: object, **__: object) -> None:
        raise OSError("disk full (simulated)")

    monkeypatch.setattr("index_builder.builder.write_manifest", boom)
    with pytest.raises(OSError, match="disk full"):
        build(ckpt, out, seed=5)
    assert verify_artifact(out)["artifact_version"] == m1["artifact_version"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["art", "ckpt"]


def test_killed_build_leaves_only_an_unloadable_temporary(ckpt: Path, tmp_path: Path) -> None:
    """A build killed before publishing leaves ``.art.tmp-*`` (never at the target) and the old artifact."""
    out = tmp_path / "art"
    m1 = build(ckpt, out)
    tmp = tmp_path / ".art.tmp-dead"
    tmp.mkdir()
    (tmp / "library.npz").write_bytes(b"partial")
    assert verify_artifact(out)["artifact_version"] == m1["artifact_version"]
    with pytest.raises(ArtifactError, match="manifest missing"):
        verify_artifact(tmp)


def test_symlink_alias_is_repointed(ckpt: Path, tmp_path: Path) -> None:
    build(ckpt, tmp_path / "v1")
    alias = tmp_path / "current"
    os.symlink("v1", alias)
    m2 = build(ckpt, alias, seed=2)
    assert alias.is_symlink()
    assert verify_artifact(alias)["artifact_version"] == m2["artifact_version"]
    assert verify_artifact(tmp_path / "v1")["artifact_version"] != m2["artifact_version"]


@pytest.mark.parametrize("kind", ["ivf", "hnsw"])
def test_approximate_index_reports_recall_against_exact(ckpt: Path, tmp_path: Path, kind: str) -> None:
    ds = tiny_dataset(n_pairs=20)
    cfg = BuildConfig(str(ckpt), index=IndexConfig(kind=kind, nlist=4, nprobe=4), segments=False)  # type: ignore[arg-type]
    m = build_artifact(cfg, tmp_path / "art", load_linear_model, dataset=ds)
    assert m["index"]["kind"] == kind
    # nprobe == nlist and a 60-vector HNSW graph are exhaustive: recall must be 1
    assert m["index"]["recall_at_1_vs_exact"] == 1.0
    art = load_artifact(tmp_path / "art", load_linear_model)
    assert art.index.ntotal == 60
    # scores are exact inner products (HNSW searches L2 on MIPS-reduced vectors and is re-scored), best first
    q = art.library.embeddings[:4] + 0.01
    scores, ids = art.search(q, 5)
    np.testing.assert_allclose(scores, np.einsum("bkd,bd->bk", art.library.embeddings[ids], q), rtol=1e-5)
    assert np.all(np.diff(scores, axis=1) <= 0)
    brute = np.argsort(-(q @ art.library.embeddings.T), axis=1)[:, :5]
    np.testing.assert_array_equal(ids, brute)


def test_recall_at_1_detects_a_lossy_index() -> None:
    rng = np.random.default_rng(0)
    x = rng.normal(size=(2000, 25)).astype(np.float32)
    ids = np.arange(2000, dtype=np.int64)
    exact = build_index(x, ids)
    ivf = build_index(x, ids, IndexConfig(kind="ivf", nlist=64, nprobe=1))
    q = rng.normal(size=(300, 25)).astype(np.float32)
    r = recall_at_1(ivf, exact, q)
    assert 0.0 < r < 1.0
    assert recall_at_1(exact, exact, q) == 1.0


def test_kill_9_during_a_build_leaves_the_last_complete_artifact(ckpt: Path, tmp_path: Path) -> None:
    """A real SIGKILL while the new artifact is being written: the old one still verifies and loads."""
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "art"
    m1 = build(ckpt, out)
    code = f"""
import time
import index_builder.builder as b
from index_builder.testing import load_linear_model, tiny_dataset
def slow(*a, **k):
    print("writing", flush=True)
    time.sleep(60)
b.write_manifest = slow
cfg = b.BuildConfig({str(ckpt)!r}, segments=False)
b.build_artifact(cfg, {str(out)!r}, load_linear_model, dataset=tiny_dataset(seed=9))
"""
    repo = Path(__file__).resolve().parents[2]
    proc = subprocess.Popen([sys.executable, "-c", code], cwd=repo, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == b"writing"
        assert any(p.name.startswith(".art.tmp-") for p in tmp_path.iterdir())
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
    time.sleep(0.1)
    assert verify_artifact(out)["artifact_version"] == m1["artifact_version"]
    assert load_artifact(out, load_linear_model).version == m1["artifact_version"]
