"""The Table-I evaluation harness: protocol (folds, targets), baselines, metrics, reports.

dme evaluate --dataset robobarista-derived --method lang-nn
"""

from dme.evaluation.protocol import FoldSplit, Method, ProtocolConfig, make_splits

__all__ = ["FoldSplit", "Method", "ProtocolConfig", "make_splits"]
