"""Motion intent: which motion an instruction asks for, learned from the library's own demonstrations, as a term of
the fused retrieval score (:func:`index_builder.language_fusion.fuse_retrieved`).

    from index_builder.motion_intent import intent_log_probs
    lp = intent_log_probs(artifact, "close the middle drawer", rows)   # (len(rows),) log P(kind of row | words)

Why: language fusion ranks the library by how alike the request's instruction is to each demonstration's, and a
sentence encoder puts "close the drawer" next to "open the drawer"; a crowd library also has demonstrations that do
something else than their instruction says. The motion a demonstration performs is in its trajectory, so the
library itself says which words go with which motion.

How: every library trajectory (the served, length-normalised one) gets its motion kind in its part frame
(:func:`dme.motion.motion_kind` with the part's y axis as up, the part-frame convention of
:mod:`dme.segmentation.frames` for an upright face; the same convention for every row, so a kind here is a motion
relative to the part, not a claim about the scene); a multinomial logistic regression (scikit-learn, C =
:data:`INTENT_C`) maps the instruction's language vector — bag of words over the library's vocabulary and the
sentence encoder's embedding (:data:`INTENT_LANGUAGE` ``both``: the verbs' own words and the encoder's reach to
paraphrases) — to P(kind | instruction). The fused score of trajectory τ gets ``motion_intent · log(P(kind(τ) |
instruction) + INTENT_FLOOR)``. Libraries over :data:`INTENT_FIT_MAX` rows are fitted on an even sample of that many;
kinds of the rows a request re-scores are computed on first use and kept. Fitted once per artifact (a few seconds
for the default library's 2,283 trajectories; the service does it at load when ``DME_MOTION_INTENT`` > 0).
The weight is chosen on the scene benchmark's val split with the fusion weight (docs/results.md); it is not in the
paper.

A face is not pressed: when the words name a face (:func:`dme.segmentation.part_words.part_kind`: "press the
drawer shut", "press the door closed"), ``press`` (a short travel into a button) gets probability 0 and the other
kinds share its mass in proportion — a drawer front or a door pressed moves as a push or a slide, the reading of
:func:`dme.motion.motion_kind`, for which a deep press is a push. The library has buttons pressed and drawers
pushed, so the word "press" alone would pull the answer to a button's demonstration.

Run the tests: ``pytest tests/index_builder/test_motion_intent.py``.
"""

from __future__ import annotations

import threading
import weakref
from dataclasses import dataclass, field

import numpy as np

from dme.data.scene_set import MOTION_KINDS
from dme.language import tokenize
from dme.motion import motion_kind
from dme.segmentation.part_words import part_kind
from index_builder.artifact import Artifact
from index_builder.library_language import prepare as prepare_language
from index_builder.library_language import query_language

INTENT_LANGUAGE = "both"
INTENT_C = 1.0
INTENT_FLOOR = 1e-3  # a kind the words never go with costs at most motion_intent · 6.9
INTENT_FIT_MAX = 20_000
MAX_MOTION_INTENT = 16.0  # the largest weight the service takes
_PART_UP = (0.0, 1.0, 0.0)
_NO_KIND = -1

_LOCK = threading.Lock()
_MODELS: weakref.WeakKeyDictionary[Artifact, _Intent] = weakref.WeakKeyDictionary()


@dataclass
class _Intent:
    coef: np.ndarray  # (K, d) logistic regression over the kinds in ``kinds``
    intercept: np.ndarray  # (K,)
    kinds: tuple[str, ...]  # the kinds the library has, in the classifier's order
    row_kind: np.ndarray  # (n,) index into ``kinds`` per library row; _NO_KIND: not computed yet
    informative: bool = True  # False: fewer than two kinds to tell apart, the term is 0 for every row
    lock: threading.Lock = field(default_factory=threading.Lock)

    def log_probs(self, query: np.ndarray, face: bool = False) -> np.ndarray:
        """(K,) log(P(kind | query) + floor) of one language vector; ``face``: the words name a face, which is not
        pressed (the module docstring)."""
        z = self.coef @ query + self.intercept
        p = np.exp(z - z.max())
        p = p / p.sum()
        if face and "press" in self.kinds and len(self.kinds) > 1:
            p[self.kinds.index("press")] = 0.0
            p = p / p.sum() if p.sum() > 0 else p
        return np.log(p + INTENT_FLOOR)


def row_kind(artifact: Artifact, row: int) -> str:
    """The motion kind of library row ``row``'s served trajectory, in its part frame (see the module docstring)."""
    return motion_kind(artifact.library.normalized_trajectory(row), np.eye(4), _PART_UP)


def _kinds_of(intent: _Intent, artifact: Artifact, rows: np.ndarray) -> np.ndarray:
    with intent.lock:
        missing = rows[intent.row_kind[rows] == _NO_KIND]
        for r in np.unique(missing):
            k = row_kind(artifact, int(r))
            intent.row_kind[r] = intent.kinds.index(k) if k in intent.kinds else len(intent.kinds)
        return intent.row_kind[rows].copy()


def prepare(artifact: Artifact) -> _Intent:
    """The artifact's intent classifier, fitted on first use and kept with the artifact."""
    with _LOCK:
        cached = _MODELS.get(artifact)
    if cached is not None:
        return cached
    from sklearn.linear_model import LogisticRegression

    table = prepare_language(artifact, INTENT_LANGUAGE)
    n = len(artifact.library)
    rows = np.flatnonzero(table.of_row >= 0)
    if len(rows) > INTENT_FIT_MAX:
        rows = rows[np.linspace(0, len(rows) - 1, INTENT_FIT_MAX).round().astype(np.int64)]
    labels = np.array([row_kind(artifact, int(r)) for r in rows])
    kinds = tuple(k for k in MOTION_KINDS if k in set(labels.tolist()))
    row_kinds = np.full(n, _NO_KIND, np.int64)
    informative = len(kinds) >= 2
    if not informative:  # one kind or none (no instructions): nothing to tell apart, the term is 0
        coef, intercept = np.zeros((1, table.vectors.shape[1])), np.zeros(1)
        kinds = kinds or (MOTION_KINDS[0],)
    else:
        lr = LogisticRegression(C=INTENT_C, max_iter=5000)
        lr.fit(table.vectors[table.of_row[rows]], labels)
        order = [list(lr.classes_).index(k) for k in kinds]
        coef, intercept = lr.coef_[order], lr.intercept_[order]
    row_kinds[rows] = [kinds.index(k) for k in labels]
    intent = _Intent(np.asarray(coef, np.float64), np.asarray(intercept, np.float64), kinds, row_kinds, informative)
    with _LOCK:
        return _MODELS.setdefault(artifact, intent)


def names_face(instruction: str) -> bool:
    """Whether the words name a face (a drawer, a door, a sash) rather than a grasp feature or nothing."""
    return part_kind(tokenize(instruction)) == "face"


def intent_log_probs(artifact: Artifact, instruction: str, rows: np.ndarray) -> np.ndarray:
    """(len(rows),) log(P(kind of each library row's trajectory | instruction) + :data:`INTENT_FLOOR`); a row whose
    kind the classifier does not know gets the floor; all zeros when the library has fewer than two kinds (or no
    instructions) to learn from."""
    intent = prepare(artifact)
    if not intent.informative:
        return np.zeros(len(rows))
    lp = intent.log_probs(query_language(artifact, instruction, INTENT_LANGUAGE), names_face(instruction))
    lp = np.append(lp, np.log(INTENT_FLOOR))
    return lp[_kinds_of(intent, artifact, np.asarray(rows, np.int64))]


def predicted_kind(artifact: Artifact, instruction: str) -> tuple[str, float]:
    """The most likely kind of ``instruction`` and its probability (for inspection and the tests)."""
    intent = prepare(artifact)
    lp = intent.log_probs(query_language(artifact, instruction, INTENT_LANGUAGE), names_face(instruction))
    k = int(np.argmax(lp))
    return intent.kinds[k], float(np.exp(lp[k]) - INTENT_FLOOR)
