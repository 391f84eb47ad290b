"""Leftovers of killed builds: the next build to the same target removes its stale ``.NAME.tmp-*`` /
``.NAME.old-*`` directories (unlocked, old enough) and ``.NAME.link-*`` symlinks, and nothing else.

    pytest tests/index_builder/test_cleanup.py
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from index_builder.artifact import TEMP_NAME, remove_stale_temps, temp_dir_for, verify_artifact
from index_builder.builder import BuildConfig, build_artifact
from index_builder.testing import LinearModel, load_linear_model, tiny_dataset

REPO = Path(__file__).resolve().parents[2]
HOUR_AGO = time.time() - 3600


@pytest.fixture()
def ckpt(tmp_path: Path) -> Path:
    return LinearModel(seed=3).save(tmp_path / "ckpt")


def build(ckpt: Path, out: Path, seed: int = 0) -> dict:
    cfg = BuildConfig(str(ckpt), segments=False)
    return build_artifact(cfg, out, load_linear_model, dataset=tiny_dataset(seed=seed))


def stale_dir(path: Path, mtime: float = HOUR_AGO) -> Path:
    path.mkdir()
    (path / "library.npz").write_bytes(b"partial")
    os.utime(path, (mtime, mtime))
    return path


def test_next_build_removes_only_stale_temporaries_of_its_target(ckpt: Path, tmp_path: Path) -> None:
    out = tmp_path / "art"
    build(ckpt, out)
    stale = [stale_dir(tmp_path / ".art.tmp-0123abcd"), stale_dir(tmp_path / ".art.old-89abcdef")]
    link = tmp_path / ".art.link-00ff00ff"
    os.symlink("art", link)
    os.utime(link, (HOUR_AGO, HOUR_AGO), follow_symlinks=False)
    stale.append(link)
    outside = stale_dir(tmp_path / "outside")
    keep = [
        stale_dir(tmp_path / ".art.tmp-fresh000"),  # not hex: not ours
        stale_dir(tmp_path / ".art.tmp-0123abcd.bak"),
        stale_dir(tmp_path / ".other.tmp-0123abcd"),  # another target's
        stale_dir(tmp_path / "art.tmp-0123abcd"),  # no leading dot
        stale_dir(tmp_path / ".art.tmp-aaaaaaaa", mtime=time.time()),  # too young: a build before its lock
        tmp_path / ".art.tmp-bbbbbbbb",  # a symlink with a temporary's name: never followed nor removed
        outside,
    ]
    os.symlink("outside", keep[5])
    os.utime(keep[5], (HOUR_AGO, HOUR_AGO), follow_symlinks=False)
    with temp_dir_for(out) as live:  # a concurrent build holding its lock, old mtime: kept
        (live / "library.npz").write_bytes(b"being written")
        os.utime(live, (HOUR_AGO, HOUR_AGO))
        assert TEMP_NAME.match(live.name)
        m2 = build(ckpt, out, seed=1)
        assert live.is_dir() and (live / "library.npz").read_bytes() == b"being written"
    assert verify_artifact(out)["artifact_version"] == m2["artifact_version"]
    for p in stale:
        assert not os.path.lexists(p), p
    for p in keep:
        assert os.path.lexists(p), p
    assert (outside / "library.npz").read_bytes() == b"partial"  # the symlink's target untouched
    assert remove_stale_temps(out) == [live]  # its block ended (a build would have published it): unlocked


def test_old_directory_kept_while_the_target_is_missing(tmp_path: Path) -> None:
    """A publish killed between its two renames (no RENAME_EXCHANGE) leaves the previous artifact only in
    ``.NAME.old-*``: never removed then."""
    old = stale_dir(tmp_path / ".art.old-0123abcd")
    tmp = stale_dir(tmp_path / ".art.tmp-0123abcd")
    assert remove_stale_temps(tmp_path / "art") == [tmp]
    assert old.is_dir()
    (tmp_path / "art").mkdir()
    assert remove_stale_temps(tmp_path / "art") == [old]


def test_temp_dir_is_removed_when_the_build_fails(tmp_path: Path) -> None:
    with pytest.raises(RuntimeError), temp_dir_for(tmp_path / "art") as tmp:
        (tmp / "x").write_text("x")
        raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []


def test_killed_build_releases_its_lock_and_the_rerun_cleans_up(ckpt: Path, tmp_path: Path) -> None:
    """A real SIGKILL while a build writes: its directory is locked while it lives, removable once it died."""
    out = tmp_path / "art"
    build(ckpt, out)
    code = f"""
import time
import index_builder.builder as b
from index_builder.testing import load_linear_model, tiny_dataset
def slow(*a, **k):
    print("writing", flush=True)
    time.sleep(60)
b.write_manifest = slow
b.build_artifact(b.BuildConfig({str(ckpt)!r}, segments=False), {str(out)!r}, load_linear_model,
                 dataset=tiny_dataset(seed=9))
"""
    proc = subprocess.Popen([sys.executable, "-c", code], cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == b"writing"
        (leftover,) = [p for p in tmp_path.iterdir() if p.name.startswith(".art.tmp-")]
        os.utime(leftover, (HOUR_AGO, HOUR_AGO))
        assert remove_stale_temps(out) == []  # the build is alive: its lock protects it
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert leftover.is_dir()
    m = build(ckpt, out, seed=2)
    assert not leftover.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["art", "ckpt"]
    assert verify_artifact(out)["artifact_version"] == m["artifact_version"]
