"""DME_SEGMENTATION_THREADS: Open3D's threads within one segmentation, by default every CPU the process may use."""

from __future__ import annotations

import os

import pytest

from service.config import Settings


def test_default_is_the_usable_cpus() -> None:
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    assert Settings().open3d_threads() == usable
    assert Settings(segmentation_threads=1).open3d_threads() == 1


def test_read_from_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("DME_SEGMENTATION_THREADS", "3")
    assert Settings().open3d_threads() == 3
    monkeypatch.setenv("DME_SEGMENTATION_THREADS", "-1")
    with pytest.raises(ValueError, match="segmentation_threads"):
        Settings()
