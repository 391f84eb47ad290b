"""The scene viewer (``GET /ui/``): one HTML page, one JavaScript module and the vendored three.js, all shipped as
package data in ``service/ui/`` and served from memory; nothing is fetched from elsewhere at run time.

Open http://localhost:8000/ui/ while ``dme serve`` runs. ``GET /ui`` redirects to ``/ui/`` (the page's URLs are
relative, so it also works behind a path prefix). Not in the OpenAPI schema: it is a page, not an API.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path

from fastapi import APIRouter, HTTPException
from fastapi.responses import RedirectResponse, Response

UI_DIR = Path(__file__).resolve().parents[2] / "ui"
_TYPES = {".html": "text/html; charset=utf-8", ".js": "text/javascript; charset=utf-8", ".md": "text/plain"}
# the files the page may load: the page, its module, and the vendored three.js modules with their licence
FILES = (
    "index.html",
    "viewer.js",
    "vendor/three/three.module.js",
    "vendor/three/three.core.js",
    "vendor/three/OrbitControls.js",
    "vendor/three/PLYLoader.js",
    "vendor/three/PCDLoader.js",
    "vendor/three/LICENSE",
    "vendor/three/README.md",
)

router = APIRouter(include_in_schema=False)


@cache
def ui_file(name: str) -> tuple[bytes, str]:
    """(content, media type) of a shipped viewer file; KeyError for any other name."""
    if name not in FILES:
        raise KeyError(name)
    path = UI_DIR / name
    return path.read_bytes(), _TYPES.get(path.suffix, "text/plain; charset=utf-8")


@router.get("/ui")
async def ui_redirect() -> RedirectResponse:
    return RedirectResponse("ui/", status_code=307)


@router.get("/ui/{name:path}")
async def ui_asset(name: str) -> Response:
    try:
        body, media = ui_file(name or "index.html")
    except KeyError:
        raise HTTPException(404, f"no viewer file {name!r}") from None
    return Response(body, media_type=media, headers={"Cache-Control": "no-cache"})
