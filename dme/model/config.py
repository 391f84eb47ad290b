"""Typed configuration of the DME model and its training; round-trips through JSON, unknown keys fail loudly.

    cfg = RunConfig(dataset="robobarista-derived", fold=1)
    RunConfig.from_json(cfg.to_json()) == cfg
    cfg = cfg.override(**{"train.t_s": 8.0, "model.dropout": 0.1})

A checkpoint's ``config.json`` is ``RunConfig.to_json()``; ``dme train --config config.json`` reproduces it.
"""

from __future__ import annotations

import dataclasses
import json
import types
import typing
from dataclasses import dataclass, field
from typing import Any, TypeVar

from dme.evaluation.decoding import DECODINGS, DEFAULT_MBR_TEMPERATURE

T = TypeVar("T")

ACTIVATIONS = ("relu", "leaky_relu", "tanh", "sigmoid")  # leaky_relu: slope model.leaky_slope
PRETRAIN_MODES = ("embedding", "sda", "none")  # full model | SDA instead of embedding pre-training | none
MARGIN_MODES = ("loss", "constant")  # Δ-augmented (the paper) | LMNN-like margin 1, no loss augmentation
PC_NORMS = ("max", "l2", "l2-center")  # point-cloud input scaling (dme.model.inputs.Normalization)
PC_FEATURES = ("auto", "coarse", "compact")  # auto: compact (2000-d) when every pair has points, else coarse
# the language input (dme.model.inputs.language_inputs): the bag of words over the training vocabulary (the paper),
# the 384-d sentence embedding of dme.language_encoder (open vocabulary), or both concatenated
LANGUAGES = ("bow", "minilm", "both")


@dataclass(frozen=True)
class ModelConfig:
    """Layer sizes of docs/method.md §3. ``pc_dim``/``lang_dim`` are set from the data at fit time."""

    pc_dim: int = 2000  # D_p: 2000 (two 10³ grids) or 1000 (the real pack's single 10³ grid)
    lang_dim: int = 231  # language input size: |V| (the training vocabulary, <unk> included), 384 or |V| + 384
    language: str = "bow"  # bow | minilm | both (LANGUAGES)
    traj_dim: int = 150  # D_τ: 15 waypoints × 10
    h1_pc: int = 250
    h1_lang: int = 150
    h2_pl: int = 125
    h1_traj: int = 100
    h2_traj: int = 100
    embed_dim: int = 25  # M
    activation: str = "relu"
    leaky_slope: float = 0.01  # negative slope of activation="leaky_relu"
    embed_activation: bool = False  # a non-linearity on the 25-d embeddings themselves (CJ: ReLU)
    dropout: float = 0.0  # on the hidden layers during fine-tuning

    def __post_init__(self) -> None:
        _choice("model.activation", self.activation, ACTIVATIONS)
        _choice("model.language", self.language, LANGUAGES)
        if not 0.0 < self.leaky_slope < 1.0:
            raise ValueError(f"model.leaky_slope: {self.leaky_slope} is not in (0, 1)")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"model.dropout: {self.dropout} is not in [0, 1)")


@dataclass(frozen=True)
class TrainConfig:
    """Training of docs/method.md §3: relevant/irrelevant sets, loss-augmented hinge, AdaDelta, early stopping."""

    seed: int = 0
    t_s: float = 10.0  # relevant: Δ(τ*, τ) < t_S
    t_d: float = 20.0  # irrelevant: Δ(τ*, τ) > t_D
    alpha: float = 0.2  # loss augmentation of the most-violating search
    margin: str = "loss"
    # Δ in the margin and the α·Δ search is multiplied by this; 1 = the paper's raw DTW-MT (margins 20–45 for dot
    # products that start near 0). 0.03 chosen on validation (docs/model.md); only the loss-augmented margin uses it
    delta_scale: float = 0.03
    pair_balanced: bool = True  # weight examples 1/|T_S,i| so that every training pair counts the same (validation)
    pretrain: str = "embedding"
    pc_features: str = "auto"
    pc_norm: str = "max"  # point-cloud input scaling: max | l2 | l2-center (dme.model.inputs.Normalization)
    use_scene: bool = True  # context cells / ray fill from the dataset's scenes when it has them
    traj_standardize: bool = True  # z-score the 150-d trajectory inputs (constants in normalization.json)
    # a second segmentation of each training part and every candidate in SDA pre-training (docs/method.md §3); "auto":
    # on when the dataset has labelled scenes (synthetic), off without (the real pack: the paper's "w/o Mult. Seg.")
    multiple_segmentations: bool | str = "auto"
    batch_size: int = 128
    lr: float = 1.0  # AdaDelta
    rho: float = 0.95
    weight_decay: float = 0.0
    max_epochs: int = 40
    eval_every: int = 50  # steps between validation evaluations (0: once per epoch)
    patience: int = 10  # evaluations without a better validation accuracy before stopping
    min_epochs: int = 1
    # pre-training
    sda_epochs: int = 30
    sda_noise: float = 0.2  # masking-noise fraction of the denoising auto-encoders
    sda_sparsity: float = 1e-3  # L1 weight on the hidden activations
    sda_batch_size: int = 128
    sda_lr: float = 1e-3  # Adam for the auto-encoders
    embed_pretrain_epochs: int = 2  # h2,pl and h2,τ stages
    threads: int = 1  # torch threads (1: deterministic and cheap for this tiny network)
    progress: bool = True
    # how scores over the library become one trajectory, in validation (early stopping) and at prediction:
    # "argmax" (the paper) or "mbr" (consensus: least expected DTW-MT, dme.evaluation.decoding)
    decode: str = "argmax"
    mbr_temperature: float = DEFAULT_MBR_TEMPERATURE
    # at prediction, the scores fused with the language similarity of each pool demo's instruction to the query
    # (dme.evaluation.fusion, not in the paper): 0 = off; a weight γ; "auto" = γ chosen per fold on the validation
    # objects from fusion.AUTO_WEIGHTS; fusion_language: bow | minilm | both
    lang_fusion: float | str = 0.0
    fusion_language: str = "bow"

    def __post_init__(self) -> None:
        _choice("train.margin", self.margin, MARGIN_MODES)
        weight = self.lang_fusion
        if weight != "auto" and (isinstance(weight, bool | str) or not weight >= 0):
            raise ValueError(f"train.lang_fusion: {self.lang_fusion!r} must be a weight >= 0 or auto")
        _choice("train.fusion_language", self.fusion_language, LANGUAGES)
        _choice("train.decode", self.decode, DECODINGS)
        if not self.mbr_temperature > 0:
            raise ValueError(f"train.mbr_temperature: {self.mbr_temperature} must be > 0")
        _choice("train.pretrain", self.pretrain, PRETRAIN_MODES)
        _choice("train.pc_features", self.pc_features, PC_FEATURES)
        _choice("train.pc_norm", self.pc_norm, PC_NORMS)
        if not isinstance(self.multiple_segmentations, bool) and self.multiple_segmentations != "auto":
            raise ValueError(f"train.multiple_segmentations: {self.multiple_segmentations!r} not true|false|auto")
        if not self.delta_scale > 0:
            raise ValueError(f"train.delta_scale: {self.delta_scale} must be > 0")
        if self.t_s > self.t_d:
            raise ValueError(f"train.t_s ({self.t_s}) must not exceed train.t_d ({self.t_d})")


@dataclass(frozen=True)
class RunConfig:
    """Everything ``dme train`` needs: the data, the fold, the method variant and both configs."""

    dataset: str = "robobarista-derived"
    data_path: str | None = None
    dataset_options: dict[str, Any] = field(default_factory=dict)
    fold: int | str = "all"  # a fold number (train on its training side) or "all" (every object)
    method: str = "dme"
    model: ModelConfig = field(default_factory=ModelConfig)
    train: TrainConfig = field(default_factory=TrainConfig)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, sort_keys=True)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> RunConfig:
        return from_dict(cls, d)

    @classmethod
    def from_json(cls, text: str) -> RunConfig:
        return cls.from_dict(json.loads(text))

    def override(self, **dotted: Any) -> RunConfig:
        """``override(**{"train.t_s": 5, "model.dropout": 0.1, "fold": 2})`` (unknown keys raise)."""
        d = self.to_dict()
        for key, value in dotted.items():
            *path, leaf = key.split(".")
            node = d
            for p in path:
                if p not in node or not isinstance(node[p], dict):
                    raise KeyError(f"unknown config key {key!r}")
                node = node[p]
            if leaf not in node:
                raise KeyError(f"unknown config key {key!r}")
            node[leaf] = value
        return RunConfig.from_dict(d)


def _choice(name: str, value: str, options: tuple[str, ...]) -> None:
    if value not in options:
        raise ValueError(f"{name}: {value!r} is not one of {', '.join(options)}")


def _coerce(tp: Any, value: Any, name: str) -> Any:
    """Check/convert a JSON value to the annotated type (ints accepted for floats, dataclasses recursed)."""
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise TypeError(f"{name}: expected an object, got {type(value).__name__}")
        return from_dict(tp, value, prefix=f"{name}.")  # type: ignore[arg-type]
    if origin in (typing.Union, types.UnionType):
        errors = []
        for arg in typing.get_args(tp):
            try:
                return _coerce(arg, value, name)
            except (TypeError, ValueError) as exc:
                errors.append(str(exc))
        raise TypeError(f"{name}: {value!r} matches none of {tp} ({'; '.join(errors)})")
    if tp is type(None):
        if value is not None:
            raise TypeError(f"{name}: expected null")
        return None
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise TypeError(f"{name}: expected a number, got {value!r}")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise TypeError(f"{name}: expected an integer, got {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise TypeError(f"{name}: expected true/false, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise TypeError(f"{name}: expected a string, got {value!r}")
        return value
    if origin is dict or tp is dict:
        if not isinstance(value, dict):
            raise TypeError(f"{name}: expected an object")
        return dict(value)
    return value


def from_dict(cls: type[T], d: dict[str, Any], prefix: str = "") -> T:
    """Build dataclass ``cls`` from ``d``; unknown keys raise ``KeyError`` naming them."""
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(d) - set(fields))
    if unknown:
        raise KeyError(f"unknown config key(s) {', '.join(prefix + k for k in unknown)}; known: {', '.join(fields)}")
    hints = typing.get_type_hints(cls)
    kwargs = {k: _coerce(hints[k], v, prefix + k) for k, v in d.items()}
    return cls(**kwargs)


METHOD_VARIANTS: dict[str, dict[str, Any]] = {
    "dme": {},
    "dme-no-pretrain": {"train.pretrain": "none"},
    "dme-sda": {"train.pretrain": "sda"},
    "dme-lmnn": {"train.margin": "constant"},
    "dme-no-multiseg": {"train.multiple_segmentations": False},  # the paper's "w/o Mult. Seg."
}


def config_for_method(method: str, base: RunConfig | None = None, **overrides: Any) -> RunConfig:
    """The RunConfig of a named variant (``dme``, ``dme-no-pretrain``, ``dme-sda``, ``dme-lmnn``, ``dme-no-multiseg``,
    ``sung2015``), each also with the suffix ``+mbr`` (``train.decode="mbr"``)."""
    base = base or RunConfig()
    name, plus, decoding = method.partition("+")
    if plus:  # "dme+mbr": the same variant, decoded by consensus (dme.evaluation.decoding) in validation and test
        if decoding != "mbr" or not name:
            raise ValueError(f"unknown method {method!r}: the only suffix is '+mbr' (e.g. dme+mbr)")
        return config_for_method(name, base, **{"train.decode": "mbr", **overrides})  # method: the variant's name
    if method == "sung2015":
        # a ranking hinge with margin 1, on the expert segmentations only (multiple segmentations are DME's)
        # leaky joint layers: with ReLU the hinge against the top-scoring τ switches every joint unit off early on
        # (constant scores, loss stuck at the margin 1.000; 4 of 5 synthetic folds); model.activation=relu: as before
        variant: dict[str, Any] = {
            "train.margin": "constant",
            "train.multiple_segmentations": False,
            "model.activation": "leaky_relu",
            # slope 0.2: at 0.01 the loss sat on the margin plateau (1.000) for 1,000+ steps in 2–3 of 5 synthetic
            # folds; at 0.2 it leaves it within the first evaluations in the two folds that stalled (docs/model.md)
            "model.leaky_slope": 0.2,
            "train.pair_balanced": False,  # the baseline as before, apart from the collapse fix
        }
    elif method in METHOD_VARIANTS:
        variant = METHOD_VARIANTS[method]
    else:
        raise ValueError(f"unknown method {method!r}; choose one of {', '.join([*METHOD_VARIANTS, 'sung2015'])}")
    return base.override(method=method, **variant, **overrides)
