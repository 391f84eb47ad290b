"""Smoke test of benchmarks/bench_grasp_fit.py on the tiny test artifact: it times the fit and the baseline map of
every sampled library trajectory and says how many the fit changed (the real run's figures: docs/benchmarks.md)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

from index_builder.testing import build_tiny_artifact

BENCH = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_grasp_fit.py"


def test_reports_the_fit_against_the_plain_map(tmp_path: Path) -> None:
    build_tiny_artifact(tmp_path / "tiny")
    cmd = [sys.executable, str(BENCH), "--artifact", str(tmp_path / "tiny"), "--rows", "24", "--points", "200"]
    text = subprocess.run(cmd, check=True, capture_output=True, text=True, timeout=300).stdout
    assert re.search(r"grasp fit: median [\d.]+ ms, p95 [\d.]+ ms over 24 trajectories", text)
    assert re.search(r"map only \(baseline\): median [\d.]+ ms", text)
    changed = int(re.search(r"changed: (\d+) of 24", text).group(1))  # type: ignore[union-attr]
    assert 0 < changed < 24  # the tiny library has 4 turns among its 24 random trajectories
