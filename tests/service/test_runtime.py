"""Runtime start-up: the grid kernels are warm before the server listens; small parts go to the event loop only
once they are; /readyz says so while they are not.

pytest tests/service/test_runtime.py
"""

from __future__ import annotations

import asyncio
from pathlib import Path

from index_builder.testing import load_linear_model
from service.config import Settings
from service.runtime import Runtime


def test_inline_part_inputs_wait_for_the_kernel_warm_up(artifacts: dict[str, Path]) -> None:
    async def scenario() -> tuple[int, int, bool, bool]:
        rt = Runtime(Settings(artifact=str(artifacts["a"]), inline_part_points=1234), load_linear_model)
        before = rt.inline_part_points()
        await rt.start()  # returns once the artifact is loaded and the kernels are warm
        try:
            await asyncio.sleep(0)  # let the done callbacks run
            return before, rt.inline_part_points(), rt.holder.current is not None, rt.warm_done
        finally:
            await rt.stop()

    before, after, loaded, done = asyncio.run(scenario())
    assert loaded and done
    assert before == 0  # not warm yet: every part on the worker threads
    assert after == 1234


def test_readyz_waits_for_the_warm_up(artifacts: dict[str, Path]) -> None:
    """Loaded but not warmed → 503 with the reason; warmed → 200 (the artifact version in both)."""
    from fastapi.testclient import TestClient

    from service.main import create_app

    app = create_app(Settings(artifact=str(artifacts["a"])), load_linear_model)
    with TestClient(app) as c:
        rt = app.state.runtime
        rt.warm_done = False  # as between the artifact load and the end of the kernels' warm-up
        r = c.get("/readyz")
        assert r.status_code == 503 and "warming up" in r.json()["detail"] and r.json()["artifact_version"]
        rt.warm_done = True
        assert c.get("/readyz").status_code == 200
