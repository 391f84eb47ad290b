"""``dme_client.html``: the self-contained scene view (the viewer's modules inlined, cloud and answer embedded).

The page in a browser, written by ``dme-client infer ... --html``, is tested in tests/service/test_ui.py.

pytest tests/clients/test_html.py
"""

from __future__ import annotations

import base64
import json
import re
from pathlib import Path

import numpy as np
import pytest
from dme_client.html import LICENSE, MODULES, embedded_cloud, scene_html, write_scene_html

REPO = Path(__file__).resolve().parents[2]
UI = REPO / "service" / "ui"

ANSWER = {
    "steps": [
        {
            "instruction": "Pull the handle",
            "segment": {"point_indices": [1, 2], "n_points": 2, "bbox_min": [0, 0, 0], "bbox_max": [1, 1, 1]},
            "trajectories": [],
            "candidates": [{"n_points": 3, "bbox_min": [0, 0, 0], "bbox_max": [1, 1, 1], "score": 0.1}],
            "confidence": {"top_score": None, "gap": None},
        }
    ],
    "artifact_version": "v-</script>-x",
}


@pytest.fixture(scope="module")
def assets() -> dict[str, str]:
    return {name: (UI / name).read_text() for name in [n for _, n in MODULES] + [LICENSE]}


def embedded(page: str) -> dict:
    m = re.search(r'<script type="application/json" id="dme-data">(.*?)</script>', page, re.S)
    assert m is not None
    return json.loads(m.group(1))


def test_page_is_self_contained_and_carries_the_data(assets: dict[str, str], tmp_path: Path) -> None:
    pts = np.random.default_rng(0).normal(size=(50, 3)).astype(np.float32)
    out = write_scene_html(tmp_path / "v.html", assets, pts, ANSWER, sensor_origin=[0, 0, 1], title="t<1>")
    page = out.read_text()
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:)?//""", page)  # nothing loaded from elsewhere
    assert '<script type="module" src' not in page and "importmap" not in page
    for elem, name in MODULES:  # every module inlined verbatim (only '</script' would be escaped)
        m = re.search(rf'<script type="text/plain" id="{elem}">\n(.*?)\n</script>', page, re.S)
        assert m is not None and m.group(1) == assets[name], name
    data = embedded(page)
    assert data["answer"] == ANSWER and data["sensor_origin"] == [0.0, 0.0, 1.0] and data["title"] == "t<1>"
    assert data["cloud"]["format"] == "f32"
    np.testing.assert_array_equal(np.frombuffer(base64.b64decode(data["cloud"]["base64"]), "<f4").reshape(-1, 3), pts)
    assert "<title>DME: t&lt;1&gt;</title>" in page
    assert page.count("</script>") == len(MODULES) + 2  # the escaped answer string adds none


def test_cloud_formats(tmp_path: Path) -> None:
    pts = np.arange(12, dtype=np.float32).reshape(4, 3)
    ply = tmp_path / "a.ply"
    ply.write_bytes(b"ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nend_header\n")
    assert embedded_cloud(ply) == {"format": "ply", "base64": base64.b64encode(ply.read_bytes()).decode()}
    assert embedded_cloud(ply.read_bytes(), "pcd")["format"] == "pcd"
    np.save(tmp_path / "a.npy", pts)
    (tmp_path / "a.xyz").write_text("\n".join(",".join(map(str, r)) for r in pts.tolist()))
    (tmp_path / "a.raw").write_bytes(pts.tobytes())
    for name in ("a.npy", "a.xyz", "a.raw"):
        e = embedded_cloud(tmp_path / name)
        assert e["format"] == "f32"
        np.testing.assert_array_equal(np.frombuffer(base64.b64decode(e["base64"]), "<f4").reshape(-1, 3), pts)
    with pytest.raises(ValueError, match="unknown extension"):
        embedded_cloud(tmp_path / "a.obj")
    with pytest.raises(ValueError, match="need format"):
        embedded_cloud(b"123")
    with pytest.raises(ValueError, match="not \\(N, 3\\)"):
        embedded_cloud(np.zeros((4, 2)))


def test_unknown_viewer_version_is_refused(assets: dict[str, str]) -> None:
    changed = {**assets, "viewer.js": assets["viewer.js"].replace("'three/addons/PLYLoader.js'", "'./ply.js'")}
    with pytest.raises(ValueError, match="PLYLoader"):
        scene_html(changed, {"format": "f32", "base64": ""}, ANSWER)
    with pytest.raises(ValueError, match="missing"):
        scene_html({}, {"format": "f32", "base64": ""}, ANSWER)
