"""Smoke test of benchmarks/bench_inference.py: one short run per thread mode prints a row for every precision
this CPU runs natively (random weights, tiny repeat counts; the real run's figures are in docs/benchmarks.md)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from dme.model.checkpoint import bf16_supported, int8_supported

BENCH = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_inference.py"


@pytest.mark.parametrize(
    "configs",
    ["1", pytest.param("1,pipe", marks=pytest.mark.slow)],  # slow: a second child process (~40 s busy)
)
def test_matrix_runs_and_reports_every_native_precision(tmp_path: Path, configs: str) -> None:
    out = tmp_path / "rows.json"
    cmd = [sys.executable, str(BENCH), "--precision", "all", "--threads", configs, "--repeats", "1", "--queries",
           "2", "--sung-queries", "1", "--max-seconds", "0.05", "--pool", "50", "--json", str(out)]  # fmt: skip
    text = subprocess.run(cmd, check=True, capture_output=True, text=True, timeout=300).stdout
    rows = json.loads(out.read_text())["rows"]
    native = ["fp32"] + [p for p, ok in (("bf16", bf16_supported()), ("int8", int8_supported())) if ok]
    for threads in configs.split(","):
        for p in native:
            got = {(r["batch"], r["what"]) for r in rows if r["threads"] == threads and r["precision"] == p}
            assert {(1, "dme"), (256, "dme"), (256, "dme-torch")} <= got, (threads, p)
    assert {r["batch"] for r in rows if r["what"] == "sung"} == {1, 256}  # Sung-2015 in the same run
    assert all(r["wall"] > 0 and r["cpu"] >= 0 for r in rows)
    assert "Sung-2015-style score_all fp32" in text and "load average" in text
