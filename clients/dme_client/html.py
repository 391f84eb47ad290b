"""One self-contained HTML file showing a scene answer in 3-D: the service's own viewer (``/ui/``) with its
JavaScript inlined and the cloud and the answer embedded, so it opens offline, from disk, in any current browser.

    dme-client infer scene.ply "Pull the handle" --html view.html

or from Python::

    with DMEClient(url) as c:
        answer = infer_json(c, "scene.ply", "Pull the handle", alternatives=4)
        write_scene_html("view.html", viewer_assets(c), "scene.ply", answer)

The viewer's files come from the service the answer came from (``GET /ui/<file>``: the same version of the
page); nothing else is fetched. The modules are kept as text in ``<script type="text/plain">`` blocks and
linked at load time through ``blob:`` URLs (ES modules cannot import an inline script), the cloud goes in as
base64 (PLY/PCD as the file's bytes, parsed by three.js's loaders like on the page; anything else as float32).
"""

from __future__ import annotations

import base64
import dataclasses
import html
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from dme_client.client import Cloud, DMEClient, SensorOptions, _Req

# (element id, file under /ui/) of every module the page needs, in link order
MODULES = (
    ("js-three-core", "vendor/three/three.core.js"),
    ("js-three", "vendor/three/three.module.js"),
    ("js-orbit", "vendor/three/OrbitControls.js"),
    ("js-ply", "vendor/three/PLYLoader.js"),
    ("js-pcd", "vendor/three/PCDLoader.js"),
    ("js-viewer", "viewer.js"),
)
LICENSE = "vendor/three/LICENSE"
# the import specifiers the loader rewrites; each must occur in its module (checked when the page is written)
SPECIFIERS = {
    "js-three": ["'./three.core.js'"],
    "js-orbit": ["'three'"],
    "js-ply": ["'three'"],
    "js-pcd": ["'three'"],
    "js-viewer": [
        "'three'",
        "'three/addons/OrbitControls.js'",
        "'three/addons/PLYLoader.js'",
        "'three/addons/PCDLoader.js'",
    ],
}

_LOADER = """
(() => {
  const text = (id) => document.getElementById(id).textContent;
  const url = (src) => URL.createObjectURL(new Blob([src], { type: 'text/javascript' }));
  const swap = (src, from, to) => src.replaceAll(from, `'${to}'`);
  const core = url(text('js-three-core'));
  const three = url(swap(text('js-three'), "'./three.core.js'", core));
  const addon = (id) => url(swap(text(id), "'three'", three));
  const addons = { OrbitControls: addon('js-orbit'), PLYLoader: addon('js-ply'), PCDLoader: addon('js-pcd') };
  let viewer = swap(text('js-viewer'), "'three'", three);
  for (const [name, u] of Object.entries(addons)) viewer = swap(viewer, `'three/addons/${name}.js'`, u);
  import(url(viewer)).catch((err) => {
    document.body.dataset.state = 'error';
    document.getElementById('status').textContent = `the viewer did not start: ${err}`;
  });
})();
"""

_STYLE = """
  html, body { margin: 0; height: 100%; font: 14px/1.4 system-ui, sans-serif; background: #14161a; color: #e6e6e6; }
  body { display: grid; grid-template-columns: 22rem 1fr; }
  aside { padding: 0.8rem; overflow: auto; border-right: 1px solid #2a2d33; }
  h1 { font-size: 1.1rem; margin: 0 0 0.6rem; word-break: break-all; }
  #status.error { color: #ff6b6b; }
  #view { position: relative; min-height: 20rem; }
  .swatch { display: inline-block; width: 0.8em; height: 0.8em; margin: 0 0.25em 0 0.5em; border-radius: 2px; }
  ol { padding-left: 1.2rem; }
  details { margin-top: 1rem; color: #889; }
"""


def viewer_assets(client: DMEClient) -> dict[str, str]:
    """The viewer's module texts and the three.js licence, by file name, from the service (``GET /ui/<file>``)."""
    return {name: str(client._send(_Req("GET", f"/ui/{name}"))) for name in [n for _, n in MODULES] + [LICENSE]}


def infer_json(
    client: DMEClient,
    scene: Cloud,
    instruction: str | Sequence[str],
    k: int = 1,
    sensor_origin: Sequence[float] | None = None,
    format: str | None = None,
    sensor: SensorOptions | None = None,
    alternatives: int = 0,
    lang_fusion: float | None = None,
    motion_intent: float | None = None,
) -> dict[str, Any]:
    """:meth:`DMEClient.infer`'s request, answered as the server's JSON document (every field, also those this
    client does not model), with ``alternatives`` runner-up candidates per step when > 0."""
    req = client._infer(
        scene, instruction, k, sensor_origin, format, sensor, lang_fusion=lang_fusion, motion_intent=motion_intent
    )
    if alternatives:
        req = dataclasses.replace(req, params=[*(req.params or []), ("alternatives", str(int(alternatives)))])
    return dict(client._send(req))


_FORMATS = {".ply": "ply", ".pcd": "pcd", ".npy": "npy", ".xyz": "xyz", ".txt": "xyz", ".csv": "xyz"}
_FORMATS.update({".raw": "raw", ".bin": "raw", ".f32": "raw"})


def embedded_cloud(cloud: Cloud, format: str | None = None) -> dict[str, str]:
    """``{"format": "ply" | "pcd" | "f32", "base64": ...}``: a PLY/PCD file's own bytes, any other cloud as
    little-endian float32 N×3 in the row order the service indexes (NaN rows kept)."""
    if isinstance(cloud, np.ndarray):
        data, fmt = cloud, "array"
    elif isinstance(cloud, str | Path):
        path = Path(cloud)
        fmt = format or _FORMATS.get(path.suffix.lower(), "")
        if not fmt:
            raise ValueError(f"{path}: unknown extension; pass format= one of ply, pcd, npy, xyz, raw")
        data = path.read_bytes()
    elif isinstance(cloud, bytes | bytearray | memoryview):
        if format is None:
            raise ValueError("raw bytes need format= (raw, npy, ply, pcd or xyz)")
        data, fmt = bytes(cloud), format
    else:
        raise TypeError(f"expected a numpy array, a path or bytes, got {type(cloud).__name__}")
    if fmt in ("ply", "pcd"):
        assert isinstance(data, bytes)
        return {"format": fmt, "base64": base64.b64encode(data).decode("ascii")}
    if fmt == "array":
        arr = np.asarray(data)
    elif fmt == "npy":
        import io

        arr = np.load(io.BytesIO(data), allow_pickle=False)  # type: ignore[arg-type]
    elif fmt == "xyz":
        text = data.decode("utf-8").replace(",", " ")  # type: ignore[union-attr]
        arr = np.loadtxt(text.splitlines(), ndmin=2, usecols=(0, 1, 2))
    elif fmt == "raw":
        arr = np.frombuffer(data, "<f4")  # type: ignore[arg-type]
    else:
        raise ValueError(f"unknown cloud format {fmt!r}; one of ply, pcd, npy, xyz, raw")
    arr = np.ascontiguousarray(np.asarray(arr, "<f4").reshape(-1, 3) if fmt == "raw" else np.asarray(arr, "<f4"))
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"points: shape {arr.shape} is not (N, 3)")
    return {"format": "f32", "base64": base64.b64encode(arr.tobytes()).decode("ascii")}


def _script_text(text: str, name: str) -> str:
    """``text`` safe inside a <script> element (no early ``</script``)."""
    if "<!--" in text:
        raise ValueError(f"{name}: contains '<!--', which cannot be inlined in a <script> element")
    return text.replace("</script", "<\\/script")


def scene_html(
    assets: Mapping[str, str],
    cloud: Mapping[str, str],
    answer: Mapping[str, Any],
    sensor_origin: Sequence[float] | None = None,
    title: str = "scene",
) -> str:
    """The page: the viewer's modules inlined, ``cloud`` (:func:`embedded_cloud`) and ``answer`` (the scene
    route's JSON document) embedded."""
    for elem, name in MODULES:
        if name not in assets:
            raise ValueError(f"viewer file {name} missing")
        for spec in SPECIFIERS.get(elem, []):
            if spec not in assets[name]:
                raise ValueError(f"{name}: import {spec} not found; this client does not know this viewer version")
    data = {
        "title": title,
        "cloud": dict(cloud),
        "answer": answer,
        "sensor_origin": None if sensor_origin is None else [float(v) for v in sensor_origin],
    }
    blocks = "\n".join(
        f'<script type="text/plain" id="{elem}">\n{_script_text(assets[name], name)}\n</script>'
        for elem, name in MODULES
    )
    payload = json.dumps(data, separators=(",", ":")).replace("<", "\\u003c")
    licence = html.escape(assets.get(LICENSE, "three.js: MIT licence"))
    t = html.escape(title)
    return f"""<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>DME: {t}</title>
<style>{_STYLE}</style>
</head>
<body data-state="loading">
<aside>
  <h1>{t}</h1>
  <div id="status">loading…</div>
  <div id="legend"></div>
  <details><summary>three.js licence</summary><pre>{licence}</pre></details>
</aside>
<main id="view"></main>
<script type="application/json" id="dme-data">{payload}</script>
{blocks}
<script>{_LOADER}</script>
</body>
</html>
"""


def write_scene_html(
    path: str | Path,
    assets: Mapping[str, str],
    cloud: Cloud,
    answer: Mapping[str, Any],
    sensor_origin: Sequence[float] | None = None,
    format: str | None = None,
    title: str | None = None,
) -> Path:
    """Write :func:`scene_html` of ``cloud`` (what was sent) and ``answer`` to ``path``; returns the path."""
    out = Path(path)
    if title is None:
        title = Path(cloud).name if isinstance(cloud, str | Path) else "scene"
    out.write_text(scene_html(assets, embedded_cloud(cloud, format), answer, sensor_origin, title), encoding="utf-8")
    return out
