"""The client distribution on sys.path when it is not pip-installed (``pip install ./clients``)."""

from __future__ import annotations

import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
if str(REPO / "clients") not in sys.path:
    sys.path.insert(0, str(REPO / "clients"))
