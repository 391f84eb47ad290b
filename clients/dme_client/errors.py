"""Typed errors carrying the server's message (its ``detail``)."""

from __future__ import annotations


class DMEError(Exception):
    """Base class of every client error."""


class DMEConnectionError(DMEError):
    """The server could not be reached (after the retries)."""


class DMEServerError(DMEError):
    """The server answered with an error status; ``message`` is the server's explanation."""

    def __init__(self, status: int, message: str) -> None:
        super().__init__(f"HTTP {status}: {message}")
        self.status = status
        self.message = message


class BadRequestError(DMEServerError):
    """400: malformed input (empty cloud, NaN, wrong shape, bad JSON)."""


class UnauthorizedError(DMEServerError):
    """401/403: missing or wrong API key, or admin disabled."""


class NotFoundError(DMEServerError):
    """404: unknown trajectory id or route."""


class PayloadTooLargeError(DMEServerError):
    """413: body or point count over the server's limit."""


class UnsupportedMediaTypeError(DMEServerError):
    """415: unknown content type or point-cloud format."""


class ValidationError(DMEServerError):
    """422: a field is wrong (empty instruction, k over the cap, bad frame, refused artifact)."""


class ServiceUnavailableError(DMEServerError):
    """503: not ready (model/index still loading)."""


_BY_STATUS: dict[int, type[DMEServerError]] = {
    400: BadRequestError,
    401: UnauthorizedError,
    403: UnauthorizedError,
    404: NotFoundError,
    413: PayloadTooLargeError,
    415: UnsupportedMediaTypeError,
    422: ValidationError,
    503: ServiceUnavailableError,
}


def error_for(status: int, message: str) -> DMEServerError:
    return _BY_STATUS.get(status, DMEServerError)(status, message)
