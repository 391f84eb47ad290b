"""Shared constants and checkers of the reliability suite (importable as ``checks`` from these tests).

``library_ids_complete(artifact_dir, dataset)`` is the crash-safety checker: every crowd trajectory of the
dataset is in the artifact's library exactly once, and nothing else is.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path

from dme.data.dataset import Dataset
from index_builder.artifact import load_artifact
from index_builder.testing import load_linear_model

ADMIN_KEY = "admin-secret-123"
API_KEY = "infer-key-456789"


def library_ids_complete(artifact: Path, dataset: Dataset) -> list[str]:
    """Problems with ``artifact``'s library against ``dataset`` (empty list: every crowd demo present exactly
    once under a unique id, index and library agree, no demo invented)."""
    art = load_artifact(artifact, load_linear_model)
    problems: list[str] = []
    want = Counter(d.demo_id for d in dataset.demos if not d.expert)
    have = Counter(e.demo_id for e in art.library.entries)
    for demo, n in sorted(have.items()):
        if n != 1:
            problems.append(f"{demo}: present {n} times")
        if demo not in want:
            problems.append(f"{demo}: not a crowd demonstration of the dataset")
    problems += [f"{demo}: missing" for demo in sorted(set(want) - set(have))]
    ids = [e.id for e in art.library.entries]
    if len(set(ids)) != len(ids):
        problems.append("library ids are not unique")
    if art.index.ntotal != len(ids):
        problems.append(f"index holds {art.index.ntotal} vectors, library {len(ids)}")
    return problems
