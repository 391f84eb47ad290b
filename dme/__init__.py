"""Deep Multimodal Embedding (Sung, Lenz & Saxena, ICRA 2017) — the core method.

Layers, one way only: ``dme`` (this package: data, trajectories, DTW-MT, representations, model, training,
evaluation, segmentation) ← ``index_builder`` (offline) ← ``service`` (online) ← ``clients``.
The core never imports FastAPI.
"""

import os as _os
import tempfile as _tempfile

__version__ = "0.1.0"

# numba's ``cache=True`` kernels (DTW-MT, grids) write their cache beside the source; where the installed package
# is read-only (a root-owned image run as another user) compiling them would fail. Send the cache to a writable
# place instead, unless the user chose one. Must run before numba is imported.
if "NUMBA_CACHE_DIR" not in _os.environ and not _os.access(_os.path.dirname(__file__), _os.W_OK):
    _os.environ["NUMBA_CACHE_DIR"] = _os.path.join(_tempfile.gettempdir(), f"dme-numba-{_os.getuid()}")
