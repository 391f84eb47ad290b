"""The HTTP answer of every error an inference request can meet, in one place: the domain exceptions of the
pipeline (:mod:`index_builder.errors`), the service's own (:class:`NotReadyError`, :class:`OverloadedError`), the core's
:class:`~dme.data.types.DataError`, the request parser's :class:`~service.payloads.RequestError` (it carries its
status) and FastAPI's validation errors; each answers ``{"detail": message}``.

    from service.errors import install_error_handlers
    install_error_handlers(app)          # service.main.create_app does this

Run the tests: ``pytest tests/service/test_errors.py -k mapping``.
"""

from __future__ import annotations

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse

from dme.data.types import DataError
from index_builder.errors import ArtifactMismatchError, BadInputError, NoCandidateError, PipelineError
from index_builder.scene_path import NoSegmentDatabaseError
from service.payloads import RequestError


class NotReadyError(PipelineError):
    """No artifact is being served (yet, or a load failed)."""


class OverloadedError(PipelineError):
    """This worker's queue is full; retry after ``retry_after_s`` seconds (``Retry-After``)."""

    def __init__(self, message: str, retry_after_s: float) -> None:
        super().__init__(message)
        self.retry_after_s = retry_after_s


STATUS: dict[type[Exception], int] = {
    BadInputError: 422,
    NoCandidateError: 422,
    ArtifactMismatchError: 422,
    NotReadyError: 503,
    NoSegmentDatabaseError: 503,
    OverloadedError: 429,
    DataError: 422,
}


def status_of(exc: Exception) -> int:
    """The HTTP status of a domain exception (its nearest class in :data:`STATUS`); 500 for anything else."""
    if isinstance(exc, RequestError):
        return exc.status
    return next((STATUS[c] for c in type(exc).__mro__ if c in STATUS), 500)


def error_response(exc: Exception) -> JSONResponse:
    """``{"detail": message}`` with the status of ``exc`` (and ``Retry-After`` when overloaded)."""
    message = exc.message if isinstance(exc, PipelineError | RequestError) else str(exc)
    headers = {"Retry-After": str(exc.retry_after_s)} if isinstance(exc, OverloadedError) else None
    return JSONResponse({"detail": message}, status_code=status_of(exc), headers=headers)


async def _domain_error(_: Request, exc: Exception) -> JSONResponse:
    return error_response(exc)


async def _validation(_: Request, exc: RequestValidationError) -> JSONResponse:
    parts = []
    for err in exc.errors():
        loc = ".".join(str(x) for x in err.get("loc", ()) if x not in ("body", "query", "path"))
        parts.append(f"{loc or 'request'}: {err.get('msg')}")
    return JSONResponse({"detail": "; ".join(parts)}, status_code=422)


def install_error_handlers(app: FastAPI) -> None:
    """Register the handlers on ``app`` (looked up by the exception's class hierarchy, also by the inference fast
    path of :mod:`service.main`)."""
    for cls in (PipelineError, NoSegmentDatabaseError, DataError, RequestError):
        app.add_exception_handler(cls, _domain_error)
    app.add_exception_handler(RequestValidationError, _validation)  # type: ignore[arg-type]
