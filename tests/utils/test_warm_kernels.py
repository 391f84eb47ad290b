"""``python -m dme.utils.warm_kernels`` (run by scripts/serve_default.sh beside the build) compiles into numba's
cache the kernels the service and the build then load: in a fresh cache directory it leaves their cache files."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def test_warm_kernels_fills_an_empty_numba_cache(tmp_path: Path) -> None:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path), "PYTHONPATH": str(REPO)}
    run = subprocess.run([sys.executable, "-m", "dme.utils.warm_kernels"], env=env, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    assert "grid kernels ready" in run.stderr and "DTW-MT kernel ready" in run.stderr
    cached = {p.name.split(".")[0] for p in tmp_path.rglob("*.nbi")}  # numba's index files, one per kernel
    assert any("grids" in n for n in cached) and any("dtw_mt" in n for n in cached), sorted(cached)
