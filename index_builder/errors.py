"""What an inference request can run into past its parsing, as domain exceptions (no HTTP in them).

    from index_builder.errors import NoCandidateError
    raise NoCandidateError("no part-sized segment found in the scene; ...")

The service answers each kind with its HTTP status in one place (:mod:`service.errors`); a library caller catches
:class:`PipelineError`. Every message says what to change.

Run the tests: ``pytest tests/service/test_errors.py -k mapping``.
"""

from __future__ import annotations


class PipelineError(Exception):
    """An inference request the pipeline cannot answer; ``message`` says why and what to change."""

    def __init__(self, message: str) -> None:
        super().__init__(message)
        self.message = message


class BadInputError(PipelineError, ValueError):
    """Request fields well-formed but not usable together (a zero up direction, two sensor poses, ...)."""


class NoCandidateError(PipelineError):
    """The scene holds no part-sized segment to rank."""


class ArtifactMismatchError(PipelineError):
    """The request needs something the served artifact was not built with (e.g. decode=mbr without its DTW-MT
    matrix)."""
