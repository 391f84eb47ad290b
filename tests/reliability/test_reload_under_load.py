"""Reload under load: 8 threads send requests to a real uvicorn while a new artifact is reloaded and then a
corrupted one is tried. Zero failed requests; every answer comes wholly from the old or the new artifact (its
version field and its hits match that artifact's own answer); requests sent after the swap completed are all
answered by the new one; the corrupted artifact is refused and the new one keeps serving.

    pytest tests/reliability/test_reload_under_load.py -s   # prints requests served during the reloads
"""

from __future__ import annotations

import shutil
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import numpy as np
import pytest
from checks import ADMIN_KEY

from index_builder.artifact import verify_artifact
from index_builder.testing import LINEAR_LOADER
from service.testing import serve_in_subprocess

THREADS = 8
PTS = np.random.default_rng(5).normal(scale=0.03, size=(400, 3)).astype("<f4")
RAW = {"Content-Type": "application/octet-stream"}
ADMIN = {"X-API-Key": ADMIN_KEY}


@pytest.fixture(scope="module")
def live(artifacts: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[str, Path]]:
    root = tmp_path_factory.mktemp("reload-load")
    shutil.copytree(artifacts["a"], root / "live")
    # shedding off (DME_MAX_WAIT_MS=0): this is about reloads, and a 429 from the wait estimate would fail it
    env = {"DME_MODEL_LOADER": LINEAR_LOADER, "DME_ADMIN_API_KEY": ADMIN_KEY, "DME_MAX_WAIT_MS": "0"}
    with serve_in_subprocess(root / "live", env) as url:
        yield url, root


def signature(doc: dict) -> tuple:
    """What makes an answer an answer of one artifact: ids, scores, sources and first waypoint of each hit."""
    return tuple(
        (h["id"], round(h["score"], 5), h["demo_id"], tuple(np.round(h["waypoints_part"][0]["position"], 6)))
        for h in doc["trajectories"]
    )


def infer(c: httpx.Client) -> httpx.Response:
    params = {"instruction": "pull the handle", "k": 3}
    return c.post("/v1/infer/part", content=PTS.tobytes(), params=params, headers=RAW)


def test_reload_under_load_drops_nothing_and_never_mixes(live: tuple[str, Path], artifacts: dict[str, Path]) -> None:
    url, root = live
    va = verify_artifact(artifacts["a"])["artifact_version"]
    vb = verify_artifact(artifacts["b"])["artifact_version"]
    bad = root / "corrupt"
    shutil.copytree(artifacts["a"], bad)
    data = bytearray((bad / "index.faiss").read_bytes())
    data[len(data) // 2] ^= 0x01
    (bad / "index.faiss").write_bytes(bytes(data))

    with httpx.Client(base_url=url, timeout=30) as c:  # each artifact's own answer, one at a time
        ref_a = signature(infer(c).json())
        traj_a = c.get("/v1/trajectories/3").json()["raw_waypoints"]
        assert c.post("/v1/admin/reload", json={"artifact": str(artifacts["b"])}, headers=ADMIN).status_code == 200
        ref_b = signature(infer(c).json())
        traj_b = c.get("/v1/trajectories/3").json()["raw_waypoints"]
        assert c.post("/v1/admin/reload", json={"artifact": str(artifacts["a"])}, headers=ADMIN).status_code == 200
    assert ref_a != ref_b and traj_a != traj_b  # the two artifacts answer differently: mixing would show
    refs = {va: ref_a, vb: ref_b}
    trajs = {va: traj_a, vb: traj_b}

    stop = threading.Event()
    records: list[tuple[float, str, bool]] = []  # (sent at, version, answer matches that version)
    failures: list[str] = []
    lock = threading.Lock()

    def worker(n: int) -> None:
        with httpx.Client(base_url=url, timeout=30) as c:
            i = 0
            while not stop.is_set():
                t0 = time.monotonic()
                try:
                    trajectory = (i + n) % 4 == 3
                    r = c.get("/v1/trajectories/3") if trajectory else infer(c)
                    if r.status_code != 200:  # an error answer has no artifact_version: record it, go on
                        with lock:
                            failures.append(f"{r.status_code} {r.text[:200]}")
                        i += 1
                        continue
                    doc = r.json()
                    version = doc["artifact_version"]
                    got, want = (doc["raw_waypoints"], trajs) if trajectory else (signature(doc), refs)
                    with lock:
                        records.append((t0, version, got == want.get(version)))
                except Exception as exc:  # a worker that dies must fail the test, not vanish with its records
                    with lock:
                        failures.append(repr(exc))
                i += 1

    threads = [threading.Thread(target=worker, args=(n,)) for n in range(THREADS)]
    for t in threads:
        t.start()
    with httpx.Client(base_url=url, timeout=60) as admin:
        time.sleep(1.5)
        r = admin.post("/v1/admin/reload", json={"artifact": str(artifacts["b"])}, headers=ADMIN)
        swapped_at = time.monotonic()
        assert r.status_code == 200 and r.json()["artifact_version"] == vb, r.text
        time.sleep(1.0)
        r = admin.post("/v1/admin/reload", json={"artifact": str(bad)}, headers=ADMIN)
        assert r.status_code == 422, r.text
        assert "index.faiss" in r.json()["detail"] and f"still serving {vb}" in r.json()["detail"]
        time.sleep(1.5)
    stop.set()
    for t in threads:
        t.join(30)

    assert failures == []
    assert all(ok for _, _, ok in records), [r for r in records if not r[2]][:5]
    versions = {v for _, v, _ in records}
    assert versions == {va, vb}
    late = [v for t0, v, _ in records if t0 > swapped_at]
    assert late and set(late) == {vb}  # sent after the swap: all on the new artifact (also after the bad reload)
    with httpx.Client(base_url=url, timeout=10) as c:
        assert c.get("/readyz").json() == {"ready": True, "artifact_version": vb, "detail": None}
        metrics = c.get("/metrics").text
    assert 'dme_reloads_total{outcome="refused"} 1.0' in metrics
    before = sum(t0 <= swapped_at for t0, _, _ in records)
    print(f"requests under reload: {len(records)} ({before} sent before the swap, {len(late)} after), 0 failed")
