"""Deep Multimodal Embedding (Sung, Lenz & Saxena, ICRA 2017) — the core method.

Layers, one way only: ``dme`` (this package: data, trajectories, DTW-MT, representations, model, training,
evaluation, segmentation) ← ``index_builder`` (offline) ← ``service`` (online) ← ``clients``.
The core never imports FastAPI.
"""

__version__ = "0.1.0"
