"""Offline index builder: embeds a dataset's crowd-demonstration library with a trained DME checkpoint into a
FAISS inner-product index and publishes a verified, self-describing artifact directory.

    dme build-index --checkpoint runs/ckpt --dataset synthetic --out artifacts/default
    python -m index_builder --checkpoint runs/ckpt --dataset synthetic --out artifacts/default

Load a published artifact with :func:`index_builder.artifact.load_artifact` (verifies every file first).
"""

from index_builder.artifact import ARTIFACT_FORMAT_VERSION, Artifact, ArtifactError, load_artifact, verify_artifact

__all__ = ["ARTIFACT_FORMAT_VERSION", "Artifact", "ArtifactError", "load_artifact", "verify_artifact"]
