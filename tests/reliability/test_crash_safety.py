"""Crash safety of the index builder: ``kill -9`` the real ``dme build-index`` CLI (``index_builder.cli.main``,
stand-in model) at seeded random moments and inside each publishing phase. After every kill the published
artifact verifies, holds every library trajectory exactly once, and is served (a running uvicorn reloads it);
temporary directories are refused by verify; a rerun completes.

    pytest tests/reliability/test_crash_safety.py -s     # prints kills survived, phases hit
"""

from __future__ import annotations

import functools
import os
import random
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import numpy as np
import pytest
from checks import ADMIN_KEY, library_ids_complete

from dme.data.loading import load_dataset
from index_builder.artifact import TEMP_NAME, ArtifactError, verify_artifact
from index_builder.testing import LINEAR_LOADER, LinearModel
from service.testing import REPO, serve_in_subprocess

N_OBJECTS = 6
RANDOM_KILLS = 8
SEED = 20261212
# the publishing steps in order; the exchange (one renameat2 call) is the commit point
PHASES = ["before-manifest", "after-manifest", "before-publish", "before-exchange", "after-exchange", "after-publish"]
PTS = np.random.default_rng(0).normal(scale=0.03, size=(300, 3)).astype("<f4")

# The CLI with the stand-in model loader; DME_PAUSE_AT=<phase> makes it print the phase and sleep there.
DRIVER = """
import os, sys, time
import index_builder.artifact as a
import index_builder.builder as b
from index_builder.testing import load_linear_model
b.default_model_loader = load_linear_model
pause = os.environ.get("DME_PAUSE_AT")
def hook(name, fn):
    def wrapped(*args, **kw):
        print("phase", "before-" + name, flush=True)
        if pause == "before-" + name:
            time.sleep(60)
        out = fn(*args, **kw)
        print("phase", "after-" + name, flush=True)
        if pause == "after-" + name:
            time.sleep(60)
        return out
    return wrapped
b.write_manifest = hook("manifest", b.write_manifest)
b.publish = hook("publish", b.publish)
a.exchange_paths = hook("exchange", a.exchange_paths)
from index_builder.cli import main
print("started", flush=True)
sys.exit(main(sys.argv[1:]))
"""


def build_cmd(ckpt: Path, out: Path, seed: int) -> list[str]:
    opts = [f"n_objects={N_OBJECTS}", f"seed={seed}"]
    args = ["--checkpoint", str(ckpt), "--dataset", "synthetic", "--out", str(out), "--no-segments"]
    return [sys.executable, "-c", DRIVER, *args, *[x for o in opts for x in ("--dataset-option", o)]]


def run_build(ckpt: Path, out: Path, seed: int, pause: str | None = None) -> subprocess.Popen[bytes]:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    if pause:
        env["DME_PAUSE_AT"] = pause
    return subprocess.Popen(
        build_cmd(ckpt, out, seed), cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL
    )


@pytest.fixture(scope="module")
def setup(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, object]]:
    root = tmp_path_factory.mktemp("crash")
    ckpt = LinearModel(3).save(root / "ckpt")
    out = root / "live"
    proc = run_build(ckpt, out, seed=0)
    t0 = time.monotonic()
    assert proc.wait(120) == 0
    build_s = time.monotonic() - t0
    env = {"DME_MODEL_LOADER": LINEAR_LOADER, "DME_ADMIN_API_KEY": ADMIN_KEY}
    with serve_in_subprocess(out, env) as url:
        yield {"root": root, "ckpt": ckpt, "out": out, "url": url, "build_s": build_s}


@functools.cache
def dataset(seed: int) -> object:
    return load_dataset("synthetic", n_objects=N_OBJECTS, seed=seed)


def check_survived(setup: dict[str, object], allowed: set[str] | None = None) -> str:
    """The published artifact verifies, is one of ``allowed`` versions (any when None), is complete (every
    trajectory of its dataset exactly once) and is served after a reload; temporary leftovers are refused."""
    out, url, root = Path(setup["out"]), str(setup["url"]), Path(setup["root"])  # type: ignore[arg-type]
    version = verify_artifact(out)["artifact_version"]
    assert allowed is None or version in allowed
    seed = int(verify_artifact(out)["config"]["dataset_options"]["seed"])
    assert library_ids_complete(out, dataset(seed)) == []  # type: ignore[arg-type]
    r = httpx.post(url + "/v1/admin/reload", headers={"X-API-Key": ADMIN_KEY}, timeout=30)
    assert r.status_code == 200 and r.json()["artifact_version"] == version, r.text
    r = httpx.post(
        url + "/v1/infer/part",
        content=PTS.tobytes(),
        params={"instruction": "open the door", "k": 2},
        headers={"Content-Type": "application/octet-stream"},
        timeout=30,
    )
    assert r.status_code == 200 and r.json()["artifact_version"] == version
    for tmp in root.iterdir():  # leftovers of killed builds: never loadable
        if tmp.name.startswith(".live."):
            assert TEMP_NAME.match(tmp.name), tmp.name
            with pytest.raises(ArtifactError):
                verify_artifact(tmp)
    return version


@pytest.mark.parametrize("phase", PHASES)
def test_kill_9_inside_each_publishing_phase(setup: dict[str, object], phase: str) -> None:
    before = verify_artifact(Path(setup["out"]))["artifact_version"]  # type: ignore[arg-type]
    seed = 7 + PHASES.index(phase)  # a different library per phase: a new publish shows as a new version
    proc = run_build(Path(setup["ckpt"]), Path(setup["out"]), seed=seed, pause=phase)  # type: ignore[arg-type]
    assert proc.stdout is not None
    assert proc.stdout.readline().strip() == b"started"
    for line in iter(proc.stdout.readline, b""):
        if line.strip() == f"phase {phase}".encode():
            break
    else:
        raise AssertionError(f"the build never reached {phase}")
    proc.send_signal(signal.SIGKILL)
    proc.wait(10)
    committed = phase in ("after-exchange", "after-publish")
    after = check_survived(setup, None if committed else {before})
    if committed:
        assert after != before  # the new one was published before the kill
    else:
        assert after == before
    if phase == "after-manifest":  # a complete temporary directory exists, and verify refuses it
        tmps = [p for p in Path(setup["root"]).iterdir() if p.name.startswith(".live.tmp-")]  # type: ignore[arg-type]
        assert any((p / "manifest.json").is_file() for p in tmps)


@pytest.mark.slow
def test_kill_9_at_random_moments_then_rerun(setup: dict[str, object]) -> None:
    rng = random.Random(SEED)
    build_s = float(setup["build_s"])  # type: ignore[arg-type]
    survived, published = 0, 0
    for i in range(RANDOM_KILLS):
        before = verify_artifact(Path(setup["out"]))["artifact_version"]  # type: ignore[arg-type]
        proc = run_build(Path(setup["ckpt"]), Path(setup["out"]), seed=100 + i)  # type: ignore[arg-type]
        time.sleep(rng.uniform(0.0, build_s * 1.2))
        finished = proc.poll() is not None
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
        assert proc.stdout is not None
        passed = [ln.split()[1].decode() for ln in proc.stdout.read().splitlines() if ln.startswith(b"phase ")]
        where = passed[-1] if passed else "before any file was written"
        after = check_survived(setup)  # the old one, or the new one when the kill came after its publish
        published += after != before
        survived += 1
        state = "after exit" if finished else f"last phase {where}"
        print(f"kill {i}: {state}; serving {'new' if after != before else 'old'}")
    proc = run_build(Path(setup["ckpt"]), Path(setup["out"]), seed=999)  # type: ignore[arg-type]
    assert proc.wait(120) == 0
    final = check_survived(setup)
    assert verify_artifact(Path(setup["out"]))["config"]["dataset_options"]["seed"] == 999  # type: ignore[arg-type]
    total = survived + len(PHASES)
    print(f"kills survived: {total} ({survived} random, {len(PHASES)} phased); {published} random after publish")
    assert final
