"""App factory: ``create_app(settings)`` builds the FastAPI app (routes, error handlers, metrics, lifespan).

uvicorn --factory service.main:app_from_env --host 0.0.0.0 --port 8000
"""

from __future__ import annotations

import contextvars
import logging
import re
import time
import uuid
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

from fastapi import FastAPI, Request
from fastapi.middleware.cors import CORSMiddleware
from fastapi.routing import APIRoute
from starlette._utils import get_route_path, is_async_callable
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from index_builder.artifact import ModelLoader
from service.api.routes import api_router
from service.api.routes.examples import add_openapi_examples
from service.config import Settings
from service.errors import install_error_handlers
from service.metrics import Metrics
from service.runtime import Runtime

log = logging.getLogger("dme.service")
access_log = logging.getLogger("dme.access")

REQUEST_ID_HEADER = "X-Request-ID"
_REQUEST_ID_OK = re.compile(r"[A-Za-z0-9._:/+=@-]{1,128}")
request_id_var: contextvars.ContextVar[str] = contextvars.ContextVar("dme_request_id", default="-")


class RequestIdFilter(logging.Filter):
    """Puts the current request's id on every log record (``%(request_id)s``; ``-`` outside a request)."""

    def filter(self, record: logging.LogRecord) -> bool:
        if not hasattr(record, "request_id"):
            record.request_id = request_id_var.get()
        return True


def configure_logging(level: str) -> None:
    """One stderr handler for the ``dme`` loggers (service messages and the access log), each line with its
    request id; idempotent, and left alone when the ``dme`` logger already has handlers (a host application's)."""
    logger = logging.getLogger("dme")
    if logger.handlers:
        return
    handler = logging.StreamHandler()
    handler.dme_request_ids = True  # type: ignore[attr-defined]
    handler.addFilter(RequestIdFilter())
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s [%(request_id)s] %(message)s"))
    logger.addHandler(handler)
    numeric = logging.getLevelName(str(level).upper())
    logger.setLevel(numeric if isinstance(numeric, int) else logging.DEBUG)  # uvicorn's "trace" → DEBUG
    logger.propagate = False


class RequestIdMiddleware:
    """A request id on every answer: the client's ``X-Request-ID`` when it is a plain token (letters, digits,
    ``._:/+=@-``, at most 128 characters), else a new one (uuid4 hex). It is set on the response header, in
    ``request_id_var`` for log lines, and in the access-log line of the request (``dme.access``, INFO, with
    ``DME_ACCESS_LOG``). An unhandled exception is logged with the id and answered 500 carrying the id.
    Outermost user middleware."""

    def __init__(self, app: ASGIApp, access: bool = True) -> None:
        self.app = app
        self.access = access

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        given = next((v for k, v in scope["headers"] if k == b"x-request-id"), None)
        rid = given.decode("latin-1") if given is not None else ""
        if not _REQUEST_ID_OK.fullmatch(rid):
            rid = uuid.uuid4().hex
        token = request_id_var.set(rid)
        scope.setdefault("state", {})["request_id"] = rid
        t0 = time.perf_counter()
        status = {"code": 0}
        header = (b"x-request-id", rid.encode("latin-1"))

        async def send_wrapper(message: Message) -> None:
            if message["type"] == "http.response.start":
                status["code"] = message["status"]
                message["headers"] = [*message.get("headers", []), header]
            await send(message)

        try:
            await self.app(scope, receive, send_wrapper)
        except Exception:
            log.exception("unhandled error in %s %s", scope.get("method"), scope.get("path"))
            if status["code"]:  # the answer already started: nothing more can be said
                raise
            body = b'{"detail":"internal server error; quote the X-Request-ID when reporting it"}'
            await send_wrapper(
                {
                    "type": "http.response.start",
                    "status": 500,
                    "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())],
                }
            )
            await send({"type": "http.response.body", "body": body})
        finally:
            if self.access and access_log.isEnabledFor(logging.INFO):
                qs = scope.get("query_string", b"")
                access_log.info(
                    '%s "%s %s%s" %d %.1f ms',
                    (scope.get("client") or ("-",))[0],
                    scope.get("method"),
                    scope.get("path"),
                    "?…" if qs else "",
                    status["code"],
                    (time.perf_counter() - t0) * 1000.0,
                )
            request_id_var.reset(token)


class MetricsMiddleware:
    """Counts requests by route template and status, and times them (pure ASGI: no body buffering)."""

    def __init__(self, app: ASGIApp, metrics: Metrics) -> None:
        self.app = app
        self.metrics = metrics

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        t0 = time.perf_counter()
        status = {"code": 500}

        async def send_wrapper(message: Message) -> None:
            if message["type"] == "http.response.start":
                status["code"] = message["status"]
            await send(message)

        try:
            await self.app(scope, receive, send_wrapper)
        finally:
            route = scope.get("route")
            name = getattr(route, "path", None) or "unmatched"
            self.metrics.requests.labels(name, str(status["code"])).inc()
            self.metrics.request_seconds.labels(name).observe(time.perf_counter() - t0)


class InferenceFastPath:
    """``POST /v1/infer/part`` and ``POST /v1/infer`` straight to their endpoints, past FastAPI's router (route
    matching across the included routers cost more CPU per request than parsing the body).

    Same responses as through the router: ``scope["route"]`` is set to the matched route (the metrics label),
    an exception from the endpoint goes to the app's own exception handler for its type (:mod:`service.errors`,
    HTTPException, ...) and anything unhandled propagates to Starlette's 500. Every other request,
    method or path (a trailing slash, GET → 405, ...) goes through the router as before. Innermost user
    middleware, so CORS and the metrics still wrap it.
    """

    PATHS = ("/v1/infer/part", "/v1/infer")

    def __init__(self, app: ASGIApp, fastapi_app: FastAPI) -> None:
        self.app = app
        self.fastapi_app = fastapi_app
        from service.api.routes import infer

        self.routes = {r.path: r for r in infer.router.routes if isinstance(r, APIRoute) and r.path in self.PATHS}
        if len(self.routes) != len(self.PATHS):
            raise RuntimeError(f"InferenceFastPath: routes {sorted(self.routes)} do not cover {self.PATHS}")

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        route = self.routes.get(get_route_path(scope)) if scope["type"] == "http" else None
        if route is None or scope["method"] != "POST":
            await self.app(scope, receive, send)
            return
        scope["route"] = route
        scope.setdefault("app", self.fastapi_app)
        request = Request(scope, receive, send)
        try:
            response = await route.endpoint(request)
        except Exception as exc:
            handler = next(
                (
                    self.fastapi_app.exception_handlers[c]
                    for c in type(exc).__mro__
                    if c in self.fastapi_app.exception_handlers
                ),
                None,
            )
            if handler is None:
                raise
            response = await handler(request, exc) if is_async_callable(handler) else handler(request, exc)
        await response(scope, receive, send)


def create_app(settings: Settings | None = None, model_loader: ModelLoader | None = None) -> FastAPI:
    settings = settings or Settings()
    runtime = Runtime(settings, model_loader)

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        await runtime.start()
        yield
        await runtime.stop()

    app = FastAPI(
        title="DME inference service",
        version="1.0",
        description="Deep Multimodal Embedding (Sung, Lenz & Saxena, ICRA 2017): manipulation trajectories "
        "for a point cloud and an instruction.",
        lifespan=lifespan,
    )
    app.state.runtime = runtime
    app.include_router(api_router)
    base_openapi = app.openapi

    def openapi_with_examples() -> dict[str, Any]:
        if app.openapi_schema is None:
            app.openapi_schema = add_openapi_examples(base_openapi())
        return app.openapi_schema

    app.openapi = openapi_with_examples  # type: ignore[method-assign]

    install_error_handlers(app)  # every error's HTTP status (service.errors)

    app.add_middleware(InferenceFastPath, fastapi_app=app)
    if settings.cors_origins:
        app.add_middleware(CORSMiddleware, allow_origins=settings.cors_origins, allow_methods=["GET", "POST"])
    app.add_middleware(MetricsMiddleware, metrics=runtime.metrics)
    app.add_middleware(RequestIdMiddleware, access=settings.access_log)
    return app


def app_from_env() -> Any:
    """For ``uvicorn --factory service.main:app_from_env``: settings from DME_* variables; the ``dme`` log lines
    (service messages, access log) go to stderr with their request ids."""
    settings = Settings()
    configure_logging(settings.log_level)
    return create_app(settings)
