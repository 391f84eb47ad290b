"""The trained default checkpoint, shipped inside the package so that the main job serves without training.

``dme/weights/default/`` is a checkpoint directory (:func:`dme.model.checkpoint.load_checkpoint`; safetensors and
JSON only, never unpickled) written by the training command :data:`TRAIN_ARGS` on the embedded synthetic dataset:

    dme train --dataset synthetic --fold all --out runs/default-checkpoint   # train it again (CPU, minutes)
    python -m dme.weights                                                    # print the shipped checkpoint's path

``tests/weights/test_default_checkpoint.py`` checks that the shipped files are what that command makes: the same
run config, the same dataset content hash, and weights that load into the network the config describes.
"""

from __future__ import annotations

from pathlib import Path

DEFAULT_CHECKPOINT = Path(__file__).resolve().parent / "default"
TRAIN_ARGS: tuple[str, ...] = ("train", "--dataset", "synthetic", "--fold", "all")


def default_checkpoint() -> Path:
    """The shipped default checkpoint directory (raises if the package was installed without its weights)."""
    if not (DEFAULT_CHECKPOINT / "model.safetensors").is_file():
        raise FileNotFoundError(
            f"{DEFAULT_CHECKPOINT}: the default checkpoint is missing from this installation; train it with "
            f"`dme {' '.join(TRAIN_ARGS)} --out runs/default-checkpoint`"
        )
    return DEFAULT_CHECKPOINT
