"""The scene viewer: its files as served (``/ui/``), the ``alternatives`` option it asks the scene route for, and
the page in a real headless Chromium (a scene sent through the form; the screenshot shows the segment
highlighted), and the file ``dme-client infer ... --html`` writes, opened from disk. The browser tests are
skipped when no Chromium is installed, except under ``CI=true`` or ``DME_REQUIRE_BROWSER=1`` (.ci/run), where a
missing browser fails them.

pytest tests/service/test_ui.py
"""

from __future__ import annotations

import hashlib
import json
import os
import re
from pathlib import Path

import httpx
import numpy as np
import pytest

from dme.geometry.pointcloud_io import ply_bytes
from dme.segmentation.toy import toy_scene
from service.api.routes.ui import FILES, UI_DIR
from service.browser import Chromium, count_color, find_chromium
from service.testing import REPO

SEGMENT_RGB = (255, 0, 255)  # viewer.js COLORS.segment
SCREENSHOT = REPO / "runs" / "ci" / "ui-screenshot.png"


@pytest.fixture(scope="module")
def scene():  # type: ignore[no-untyped-def]
    return toy_scene("box_lever_handle", n_points=20_000, seed=0)


def require_chromium() -> str:
    exe = find_chromium()
    if exe is None:
        if os.environ.get("CI", "").lower() in ("1", "true", "yes") or os.environ.get("DME_REQUIRE_BROWSER") == "1":
            pytest.fail("CI (CI=true or DME_REQUIRE_BROWSER=1) but no Chromium: apt-get install -y chromium")
        pytest.skip("no Chromium installed (apt-get install -y chromium)")
    return exe


def test_ui_files_are_served_without_outside_urls(server: str) -> None:
    r = httpx.get(server + "/ui", follow_redirects=False)
    assert r.status_code == 307 and r.headers["location"] == "ui/"
    page = httpx.get(server + "/ui/")
    assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
    assert '<script type="module" src="./viewer.js">' in page.text
    for name in FILES:
        r = httpx.get(f"{server}/ui/{name}")
        assert r.status_code == 200, name
        assert r.content == (UI_DIR / name).read_bytes()
        if name.endswith((".html", ".js")):  # nothing loads from elsewhere: no CDN, no absolute URL in imports
            assert not re.search(r"""(src|href)\s*=\s*["']?https?://""", r.text), name
            assert not re.search(r"""(import|from)\s*\(?\s*["']https?://""", r.text), name
    js = httpx.get(server + "/ui/viewer.js")
    assert js.headers["content-type"].startswith("text/javascript")
    assert httpx.get(server + "/ui/../service/main.py").status_code == 404
    assert httpx.get(server + "/ui/vendor/three/three.webgpu.js").status_code == 404
    assert "/ui/" not in httpx.get(server + "/openapi.json").text


def test_vendored_three_matches_its_readme() -> None:
    """The README's table names every vendored file with its sha256 (the pin is checkable)."""
    vendor = UI_DIR / "vendor" / "three"
    table = dict(re.findall(r"^\| (\S+) \| \S+ \| `([0-9a-f]{64})` \|$", (vendor / "README.md").read_text(), re.M))
    shipped = {Path(n).name for n in FILES if n.startswith("vendor/") and not n.endswith("README.md")}
    assert set(table) == shipped
    for name, digest in table.items():
        assert hashlib.sha256((vendor / name).read_bytes()).hexdigest() == digest, name
    assert "three@0.187.0" in (vendor / "README.md").read_text()
    assert "REVISION = '187'" in (vendor / "three.core.js").read_text()


def test_alternatives_lists_runner_up_candidates(server: str, scene) -> None:  # type: ignore[no-untyped-def]
    params = {"instruction": "Pull the handle", "sensor_origin": ",".join(map(str, scene.sensor_origin))}
    body = ply_bytes(scene.points)
    headers = {"Content-Type": "model/ply"}
    plain = httpx.post(server + "/v1/infer", params=params, content=body, headers=headers, timeout=120).json()
    assert "candidates" not in plain["steps"][0]
    r = httpx.post(
        server + "/v1/infer", params={**params, "alternatives": 3}, content=body, headers=headers, timeout=120
    )
    assert r.status_code == 200, r.text
    step = r.json()["steps"][0]
    assert step["segment"]["point_indices"] == plain["steps"][0]["segment"]["point_indices"]
    cands = step["candidates"]
    assert 1 <= len(cands) <= 3
    scores = [c["score"] for c in cands]
    assert scores == sorted(scores, reverse=True) and scores[0] <= step["segment"]["score"] + 1e-9
    assert sum(scores) + step["segment"]["score"] <= 1.0 + 1e-6  # the same renormalised scale
    for c in cands:
        assert c["n_points"] > 0 and np.all(np.asarray(c["bbox_min"]) <= np.asarray(c["bbox_max"]))
        assert c["bbox_min"] != step["segment"]["bbox_min"] or c["bbox_max"] != step["segment"]["bbox_max"]
    bad = httpx.post(
        server + "/v1/infer", params={**params, "alternatives": 11}, content=body, headers=headers, timeout=60
    )
    assert bad.status_code == 422 and "alternatives" in bad.json()["detail"]


def test_browser_sends_a_scene_and_shows_the_segment(server: str, scene, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    exe = require_chromium()
    cloud = tmp_path / "scene.ply"
    cloud.write_bytes(ply_bytes(scene.points))
    origin = ",".join(f"{v:.6f}" for v in scene.sensor_origin)
    with Chromium(exe) as browser:
        page = browser.page(width=1200, height=800)
        page.goto(server + "/ui/")
        page.wait_for("document.body.dataset.state === 'idle'", timeout_s=20)
        before = page.screenshot()
        page.set_files("input[name=file]", [cloud])
        page.evaluate(
            "(() => { const f = document.getElementById('query'); f.instruction.value = 'Pull the handle';"
            f" f.sensor_origin.value = '{origin}'; document.getElementById('send').click(); }})()"
        )
        page.wait_for("['done', 'error'].includes(document.body.dataset.state)", timeout_s=60)
        status = page.evaluate("document.getElementById('status').textContent")
        assert page.evaluate("document.body.dataset.state") == "done", (status, page.console)
        png = page.screenshot()
        answer = page.evaluate("window.dme.answer")
        # a large cloud is thinned for display, its segment points all kept (600k random points, the same answer)
        big = page.evaluate(
            "window.dme.view.show(Float32Array.from({length: 3 * 600000}, Math.random), window.dme.answer)"
        )
    SCREENSHOT.parent.mkdir(parents=True, exist_ok=True)
    SCREENSHOT.write_bytes(png)
    n_seg = len(answer["steps"][0]["segment"]["point_indices"])
    assert f"{n_seg} segment points highlighted" in status
    assert answer["steps"][0]["candidates"], "the page asks for runner-up candidates"
    assert count_color(before, SEGMENT_RGB) == 0
    assert big["stride"] == 3 and big["segment"] == n_seg and big["drawn"] <= 250_000 + n_seg
    highlighted = count_color(png, SEGMENT_RGB)
    grey = count_color(png, (0x8A, 0x90, 0x99), tolerance=12)
    assert highlighted > 300, f"{highlighted} segment-coloured pixels; console: {page.console}"
    assert grey > 300, f"{grey} cloud-coloured pixels"


def test_cli_html_file_opens_offline_with_the_segment_highlighted(server: str, scene, tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    from dme_client.cli import main

    cloud = tmp_path / "scene.ply"
    cloud.write_bytes(ply_bytes(scene.points))
    out = tmp_path / "view.html"
    origin = [f"{v:.6f}" for v in scene.sensor_origin]
    rc = main(["--url", server, "--timeout", "120", "infer", str(cloud), "Pull the handle", "--sensor-origin", *origin,
               "--html", str(out)])  # fmt: skip
    printed = capsys.readouterr()
    assert rc == 0, printed.err
    assert f"wrote {out}" in printed.err
    n_seg = len(json.loads(printed.out)["steps"][0]["segment"]["point_indices"])
    page = out.read_text()
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:)?//""", page)
    exe = require_chromium()
    with Chromium(exe) as browser:  # a file:// page, the service not asked again (it could be down)
        page_ = browser.page(width=1200, height=800)
        page_.goto(out.resolve().as_uri())
        page_.wait_for("['done', 'error'].includes(document.body.dataset.state)", timeout_s=60)
        status = page_.evaluate("document.getElementById('status').textContent")
        assert page_.evaluate("document.body.dataset.state") == "done", (status, page_.console)
        png = page_.screenshot()
        assert page_.evaluate("window.dme.answer.steps[0].candidates.length") >= 1
    (SCREENSHOT.parent).mkdir(parents=True, exist_ok=True)
    (SCREENSHOT.parent / "ui-html-screenshot.png").write_bytes(png)
    assert f"{n_seg} segment points highlighted" in status
    assert count_color(png, SEGMENT_RGB) > 300


def test_alternatives_per_step_of_a_manual_with_a_json_body(server: str, scene) -> None:  # type: ignore[no-untyped-def]
    body = {
        "points": np.round(scene.points, 5).tolist(),
        "steps": ["Pull the handle", "Push the lever down"],
        "sensor_origin": scene.sensor_origin.tolist(),
    }
    r = httpx.post(server + "/v1/infer", params={"alternatives": 2}, json=body, timeout=120)
    assert r.status_code == 200, r.text
    steps = r.json()["steps"]
    assert [s["instruction"] for s in steps] == body["steps"]
    for s in steps:
        assert 1 <= len(s["candidates"]) <= 2
        assert all(c["score"] <= s["segment"]["score"] + 1e-9 for c in s["candidates"])
