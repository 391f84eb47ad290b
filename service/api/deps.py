"""Dependency aliases that keep routes short (and overridable in tests via ``app.dependency_overrides``).

They are ``async def`` on purpose: FastAPI runs a plain ``def`` dependency in its thread pool, a thread hop per
dependency per request (the part route had four), which cost more CPU than the dependencies themselves.
"""

from __future__ import annotations

import hmac
from dataclasses import dataclass
from typing import Annotated

import faiss
from fastapi import Depends, HTTPException, Request
from pydantic import SecretStr

from index_builder.artifact import Artifact
from service.config import Settings
from service.errors import NotReadyError
from service.runtime import Runtime


async def get_runtime(request: Request) -> Runtime:
    return request.app.state.runtime


RuntimeDep = Annotated[Runtime, Depends(get_runtime)]


async def get_settings(runtime: RuntimeDep) -> Settings:
    return runtime.settings


SettingsDep = Annotated[Settings, Depends(get_settings)]


def current_artifact(runtime: Runtime) -> Artifact:
    """The artifact this request will use from start to end (a reload swaps only later requests); 503 if none
    (:class:`~service.errors.NotReadyError`)."""
    art = runtime.holder.current
    if art is None:
        raise NotReadyError("the model and index are not loaded yet; retry shortly (see /readyz)")
    return art


async def get_artifact(runtime: RuntimeDep) -> Artifact:
    return current_artifact(runtime)


ArtifactDep = Annotated[Artifact, Depends(get_artifact)]


@dataclass(frozen=True)
class ModelHandle:
    model: object
    version: str


async def get_model(art: ArtifactDep) -> ModelHandle:
    return ModelHandle(art.model, art.version)


async def get_index(art: ArtifactDep) -> faiss.Index:
    return art.index


ModelDep = Annotated[ModelHandle, Depends(get_model)]
IndexDep = Annotated[faiss.Index, Depends(get_index)]


def _key_matches(given: str | None, expected: SecretStr) -> bool:
    return given is not None and hmac.compare_digest(given.encode(), expected.get_secret_value().encode())


def _presented_key(request: Request) -> str | None:
    key = request.headers.get("x-api-key")
    if key is None:
        auth = request.headers.get("authorization", "")
        if auth.lower().startswith("bearer "):
            key = auth[7:].strip()
    return key


def check_inference_key(request: Request, settings: Settings) -> None:
    """401 unless the request presents the inference API key (when one is set)."""
    if settings.api_key is not None and not _key_matches(_presented_key(request), settings.api_key):
        raise HTTPException(
            401, "missing or wrong API key; send header X-API-Key", headers={"WWW-Authenticate": "ApiKey"}
        )


async def require_inference_key(request: Request, settings: SettingsDep) -> None:
    check_inference_key(request, settings)


async def require_admin_key(request: Request, settings: SettingsDep) -> None:
    if settings.admin_api_key is None:
        raise HTTPException(403, "admin routes are disabled; set DME_ADMIN_API_KEY to enable them")
    if not _key_matches(_presented_key(request), settings.admin_api_key):
        raise HTTPException(
            401, "missing or wrong admin API key; send header X-API-Key", headers={"WWW-Authenticate": "ApiKey"}
        )


InferenceAuth = Depends(require_inference_key)
AdminAuth = Depends(require_admin_key)
