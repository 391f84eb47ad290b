"""Runtime start-up: small parts go to the event loop only once the grid kernels are warm.

pytest tests/service/test_runtime.py
"""

from __future__ import annotations

import asyncio
from pathlib import Path

from index_builder.testing import load_linear_model
from service.config import Settings
from service.runtime import Runtime


def test_inline_part_inputs_wait_for_the_kernel_warm_up(artifacts: dict[str, Path]) -> None:
    async def scenario() -> tuple[int, int, bool]:
        rt = Runtime(Settings(artifact=str(artifacts["a"]), inline_part_points=1234), load_linear_model)
        before = rt.inline_part_points()
        await rt.start()
        try:
            await rt._warm
            await asyncio.sleep(0)  # let the done callbacks run
            return before, rt.inline_part_points(), rt.holder.current is not None
        finally:
            await rt.stop()

    before, after, loaded = asyncio.run(scenario())
    assert loaded
    assert before == 0  # not warm yet: every part on the worker threads
    assert after == 1234
