"""Typed errors carrying the server's message (its ``detail``).

Every status the service documents maps to its own class (:func:`error_for`); an undocumented 5xx (a proxy in
front, a crash) is an :class:`InternalServerError`, any other status the base :class:`DMEServerError`.
"""

from __future__ import annotations


class DMEError(Exception):
    """Base class of every client error."""


class DMEConnectionError(DMEError):
    """The server could not be reached (after the retries)."""


class DMETimeoutError(DMEConnectionError):
    """No (complete) answer within the client's ``timeout``; a read timeout is not retried (the server may still
    be working on the request)."""


class DMEServerError(DMEError):
    """The server answered with an error status; ``message`` is the server's explanation; ``retry_after`` the
    seconds its ``Retry-After`` header asked for (None without one)."""

    def __init__(self, status: int, message: str, retry_after: float | None = None) -> None:
        super().__init__(f"HTTP {status}: {message}")
        self.status = status
        self.message = message
        self.retry_after = retry_after


class BadRequestError(DMEServerError):
    """400: malformed input (empty cloud, NaN, wrong shape, bad JSON)."""


class UnauthorizedError(DMEServerError):
    """401: missing or wrong API key (also the base of :class:`ForbiddenError`, 403)."""


class ForbiddenError(UnauthorizedError):
    """403: admin routes disabled on the server (``DME_ADMIN_API_KEY`` unset)."""


class NotFoundError(DMEServerError):
    """404: unknown trajectory id or route."""


class ConflictError(DMEServerError):
    """409: another reload is still in progress (``POST /v1/admin/reload``); retry later."""


class RequestTimeoutError(DMEServerError):
    """408: the server did not receive the whole body within ``DME_BODY_TIMEOUT_S`` (slow or stalled upload)."""


class PayloadTooLargeError(DMEServerError):
    """413: body or point count over the server's limit."""


class UnsupportedMediaTypeError(DMEServerError):
    """415: unknown content type or point-cloud format."""


class ValidationError(DMEServerError):
    """422: a field is wrong (empty instruction, k over the cap, bad frame, refused artifact)."""


class TooManyRequestsError(DMEServerError):
    """429: rate limited (by a proxy in front of the service); retried while ``Retry-After`` is short."""


class InternalServerError(DMEServerError):
    """500, or any other 5xx without a class of its own: a server-side failure (report it with the message)."""


class BadGatewayError(DMEServerError):
    """502: a proxy in front of the service got no valid answer from it."""


class ServiceUnavailableError(DMEServerError):
    """503: not ready (model/index still loading); retried."""


class GatewayTimeoutError(DMEServerError):
    """504: a proxy in front of the service timed out waiting for it."""


class PoorFitError(DMEError):
    """The client refused an answer (``min_fitness``): a step's best trajectory fits the observed part too poorly
    (``fitness`` below ``min_fitness``, or unknown) to execute; ``result`` is the whole answer, for inspection."""

    def __init__(self, step: int, instruction: str, fitness: float | None, min_fitness: float, result: object) -> None:
        told = "unknown (the server reports no fit)" if fitness is None else f"{fitness:.3f}"
        super().__init__(
            f"poor fit: step {step} ({instruction!r}): fitness {told} < min_fitness {min_fitness}; "
            "do not execute (re-observe the part, or ask with refine='icp')"
        )
        self.step = step
        self.fitness = fitness
        self.min_fitness = min_fitness
        self.result = result


BY_STATUS: dict[int, type[DMEServerError]] = {
    400: BadRequestError,
    401: UnauthorizedError,
    403: ForbiddenError,
    404: NotFoundError,
    408: RequestTimeoutError,
    409: ConflictError,
    413: PayloadTooLargeError,
    415: UnsupportedMediaTypeError,
    422: ValidationError,
    429: TooManyRequestsError,
    500: InternalServerError,
    502: BadGatewayError,
    503: ServiceUnavailableError,
    504: GatewayTimeoutError,
}


def error_for(status: int, message: str, retry_after: float | None = None) -> DMEServerError:
    """The typed error of an HTTP error status."""
    cls = BY_STATUS.get(status, InternalServerError if status >= 500 else DMEServerError)
    return cls(status, message, retry_after)
