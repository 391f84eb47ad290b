"""Runtime start-up: the grid kernels are warm before start() returns (so before the server listens); small
parts go to the event loop only when they are; a failed warm-up still starts the service, with every part on the
worker threads.

pytest tests/service/test_runtime.py
"""

from __future__ import annotations

import asyncio
from pathlib import Path

import pytest

from index_builder.testing import load_linear_model
from service import runtime as runtime_module
from service.config import Settings
from service.runtime import Runtime


def _start(artifact: Path) -> tuple[int, int, bool]:
    async def scenario() -> tuple[int, int, bool]:
        rt = Runtime(Settings(artifact=str(artifact), inline_part_points=1234), load_linear_model)
        before = rt.inline_part_points()
        await rt.start()  # returns once the artifact is loaded and the warm-up has finished
        try:
            return before, rt.inline_part_points(), rt.holder.current is not None
        finally:
            await rt.stop()

    return asyncio.run(scenario())


def test_start_returns_with_the_kernels_warm(artifacts: dict[str, Path]) -> None:
    before, after, loaded = _start(artifacts["a"])
    assert loaded
    assert before == 0  # not warm yet: every part on the worker threads
    assert after == 1234


def test_a_failed_warm_up_still_starts_with_parts_on_the_threads(
    artifacts: dict[str, Path], monkeypatch: pytest.MonkeyPatch
) -> None:
    def broken() -> None:
        raise RuntimeError("no compiler")

    monkeypatch.setattr(runtime_module, "warm_grid_kernels", broken)
    _, after, loaded = _start(artifacts["a"])
    assert loaded and after == 0
