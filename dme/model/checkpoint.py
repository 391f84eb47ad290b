"""Self-describing checkpoints: a directory that says how it was made and rebuilds its inputs.

ckpt/
  model.safetensors    weights (no pickle)
  config.json          the full RunConfig: `dme train --config ckpt/config.json --out ...` reproduces it
  vocab.json           the training vocabulary (<unk> first)
  normalization.json   the input scaling constants (point-cloud scale, trajectory mean/std, grid kind)
  meta.json            data content hash, seed, fold, metrics, versions, parameter count, language input
                       (``language``: model.language; ``language_encoder``: the sentence encoder's id or null)

from dme.model.checkpoint import load_checkpoint
m = load_checkpoint("ckpt")
pc, bow = m.pair_inputs(pair)                          # or m.pair_inputs((points, tokens)), or keywords
                                                       # bow: the language input of model.language (bow|minilm|both)
z_pl = m.embed_pairs(pc, bow)                          # (B, 25) float32
z_t = m.embed_trajectories(m.trajectory_inputs(trajs)) # (B, 25) float32

Inference precision of the pair (query) branch Φ_PL: ``load_checkpoint("ckpt", precision="bf16")`` or
``m.set_precision("int8")``. ``fp32`` (default) is the trained network untouched; ``bf16`` runs the first-layer
matmuls (point cloud 2000→250, language |V|→150: ≈ 90 % of the FLOPs) in bfloat16 with float32 activations after
them, only where the CPU has native bf16 (AVX512-BF16 / AMX; :func:`bf16_supported`); ``int8`` is torch's
dynamic int8 quantisation of every Φ_PL linear layer (weights int8 per tensor, activations quantised per batch;
``torch.ao.quantization.quantize_dynamic``, deprecated in torch 2.13 but present). The trajectory branch Φ_T —
and hence the trajectory library — always stays float32. What each costs in answers and gains in speed:
docs/benchmarks.md, "Inference speed" (``python benchmarks/bench_inference.py --precision all``).
"""

from __future__ import annotations

import copy
import json
import platform
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, cast, get_args

import numpy as np
import torch
from safetensors.torch import load_file, save_file

from dme.data.dataset import Dataset
from dme.data.types import Pair, Scene, Trajectory
from dme.language import Vocabulary
from dme.language_encoder import encoder_id
from dme.model.config import RunConfig
from dme.model.inputs import Normalization, language_dim, language_inputs, raw_pc_feature, scene_context
from dme.model.network import DMENetwork, parameter_count
from dme.model.trained import TrainedModel

FORMAT_VERSION = 1
FILES = ("model.safetensors", "config.json", "vocab.json", "normalization.json", "meta.json")

Precision = Literal["fp32", "bf16", "int8"]
PRECISIONS: tuple[str, ...] = get_args(Precision)
PL_LAYERS = ("pc1", "lang1", "pc2", "lang2", "pl3")  # the Φ_PL linear layers of DMENetwork
BF16_LAYERS = ("pc1", "lang1")  # the first layers: ≈ 90 % of Φ_PL's multiply-adds (2000-d grids)
INT8_LAYERS = PL_LAYERS


def _cpu_flags() -> set[str]:
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return set()
    for line in text.splitlines():
        if line.startswith("flags"):
            return set(line.partition(":")[2].split())
    return set()


def bf16_supported() -> bool:
    """True where the CPU multiplies bfloat16 natively (AVX512-BF16 or AMX-BF16) and oneDNN is there. Elsewhere
    torch would emulate bf16 (slower than float32), so :meth:`LoadedModel.set_precision` refuses it."""
    if not torch.backends.mkldnn.is_available():
        return False
    if "AMX" in torch.backends.cpu.get_cpu_capability().upper():
        return True
    return bool({"avx512_bf16", "amx_bf16"} & _cpu_flags())


def int8_supported() -> bool:
    """True where torch has an x86 (fbgemm) quantised-matmul engine for dynamic int8 linear layers."""
    return bool({"x86", "fbgemm"} & set(torch.backends.quantized.supported_engines))


class _BF16Linear(torch.nn.Module):
    """A linear layer computed in bfloat16 (float32 in and out): oneDNN's bf16 matmul, fp32 accumulation."""

    def __init__(self, linear: torch.nn.Linear) -> None:
        super().__init__()
        self.weight = torch.nn.Parameter(linear.weight.detach().to(torch.bfloat16), requires_grad=False)
        bias = linear.bias.detach().to(torch.bfloat16) if linear.bias is not None else None
        self.bias = None if bias is None else torch.nn.Parameter(bias, requires_grad=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.nn.functional.linear(x.to(torch.bfloat16), self.weight, self.bias).float()


def pl_network(network: torch.nn.Module, precision: str) -> torch.nn.Module:
    """A copy of ``network`` whose Φ_PL runs at ``precision`` (``fp32``: ``network`` itself, not a copy).
    Raises ``ValueError`` for an unknown precision or one this CPU / torch build cannot run natively."""
    if precision not in PRECISIONS:
        raise ValueError(f"precision {precision!r}: expected one of {', '.join(PRECISIONS)}")
    if precision == "fp32":
        return network
    if not isinstance(network, DMENetwork):
        raise TypeError(f"precision {precision}: only DME networks (separate Φ_PL) have a reduced-precision mode")
    if precision == "bf16":
        if not bf16_supported():
            raise ValueError(
                f"precision bf16: this CPU has no native bfloat16 matmul (torch capability "
                f"{torch.backends.cpu.get_cpu_capability()}, no avx512_bf16/amx_bf16 flag); use fp32 or int8"
            )
        net = copy.deepcopy(network).eval()
        for name in BF16_LAYERS:
            setattr(net, name, _BF16Linear(getattr(net, name)))
        return net
    if not int8_supported():
        raise ValueError(
            f"precision int8: torch has no x86/fbgemm quantised engine here "
            f"({torch.backends.quantized.supported_engines}); use fp32"
        )
    with warnings.catch_warnings():  # torch.ao.quantization's deprecation notices (the API still works in 2.13)
        warnings.simplefilter("ignore", DeprecationWarning)
        warnings.simplefilter("ignore", UserWarning)
        from torch.ao.quantization import quantize_dynamic

        return quantize_dynamic(copy.deepcopy(network).eval(), set(INT8_LAYERS), dtype=torch.qint8)


def _versions() -> dict[str, str]:
    import safetensors

    import dme

    return {
        "dme": getattr(dme, "__version__", "0.1.0"),
        "torch": torch.__version__,
        "numpy": np.__version__,
        "safetensors": safetensors.__version__,
        "python": platform.python_version(),
    }


def save_checkpoint(
    directory: str | Path,
    trained: TrainedModel,
    dataset: Dataset | None = None,
    fold: int | str | None = None,
    metrics: dict[str, Any] | None = None,
) -> Path:
    """Write ``trained`` into ``directory`` (created; existing checkpoint files are replaced)."""
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    state = {k: v.detach().contiguous().clone() for k, v in trained.network.state_dict().items()}
    save_file(state, str(out / "model.safetensors"), metadata={"format": str(FORMAT_VERSION)})
    (out / "config.json").write_text(trained.config.to_json() + "\n")
    (out / "vocab.json").write_text(trained.vocab.to_json() + "\n")
    (out / "normalization.json").write_text(trained.norm.to_json() + "\n")
    meta = {
        "format_version": FORMAT_VERSION,
        "method": trained.config.method,
        "dataset": dataset.name if dataset is not None else trained.config.dataset,
        "data_content_hash": dataset.content_hash if dataset is not None else None,
        "fold": trained.config.fold if fold is None else fold,
        "seed": trained.config.train.seed,
        "parameters": parameter_count(trained.network),
        "metrics": metrics if metrics is not None else trained.best,
        "history": trained.history,
        "train_seconds": trained.seconds,
        "versions": _versions(),
        "language": trained.config.model.language,
        "language_encoder": encoder_id(trained.config.model.language),
        "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    (out / "meta.json").write_text(json.dumps(meta, indent=1, default=float) + "\n")
    return out


def _build_network(config: RunConfig) -> torch.nn.Module:
    if config.method == "sung2015":
        from dme.model.sung2015 import Sung2015Network

        return Sung2015Network(config.model)
    return DMENetwork(config.model)


@dataclass
class LoadedModel:
    """A checkpoint ready for inference (the service's view of the model)."""

    network: torch.nn.Module
    config: RunConfig
    vocab: Vocabulary
    norm: Normalization
    meta: dict[str, Any]
    path: Path
    precision: Precision = "fp32"
    _pl_net: torch.nn.Module | None = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        self.set_precision(self.precision)

    def set_precision(self, precision: str) -> None:
        """Run Φ_PL (:meth:`embed_pairs`) at ``fp32`` | ``bf16`` | ``int8`` from now on; Φ_T stays float32.
        Raises ``ValueError`` where the precision is unknown or not native here (see :func:`bf16_supported`)."""
        if precision not in PRECISIONS:
            raise ValueError(f"precision {precision!r}: expected one of {', '.join(PRECISIONS)}")
        self._pl_net = None if precision == "fp32" else pl_network(self.network, precision)
        self.precision = cast(Precision, precision)

    @property
    def embedding_dim(self) -> int:
        return self.config.model.embed_dim

    def _check_dme(self) -> DMENetwork:
        if not isinstance(self.network, DMENetwork):
            raise TypeError(f"{self.config.method} checkpoints have no separate embeddings; use score_all")
        return self.network

    def language_inputs(self, token_lists: Sequence[Sequence[str]], texts: Sequence[str] | None = None) -> np.ndarray:
        """(B, lang_dim) language inputs of tokenised instructions, as the model was trained (``model.language``;
        the encoder sees ``texts``, by default each token list joined: see :func:`dme.model.inputs.language_inputs`)."""
        return language_inputs(self.vocab, self.config.model.language, [list(t) for t in token_lists], texts)

    def embed_pairs(self, pc: np.ndarray, bow: np.ndarray) -> np.ndarray:
        """(B, D_p) normalised point-cloud inputs and (B, lang_dim) language inputs (:meth:`language_inputs`: bags
        of words, sentence embeddings or both) → (B, 25) float32 Φ_PL (computed at :attr:`precision`)."""
        net = self._check_dme()
        if self._pl_net is not None:
            net = cast(DMENetwork, self._pl_net)
        with torch.no_grad():
            z = net.embed_pl(torch.as_tensor(np.asarray(pc, np.float32)), torch.as_tensor(np.asarray(bow, np.float32)))
        return z.numpy().astype(np.float32, copy=False)

    def embed_trajectories(self, traj150: np.ndarray) -> np.ndarray:
        """(B, 150) **normalised** trajectory inputs (see :meth:`trajectory_inputs`) → (B, 25) float32 Φ_T."""
        net = self._check_dme()
        with torch.no_grad():
            z = net.embed_traj(torch.as_tensor(np.asarray(traj150, np.float32)))
        return z.numpy().astype(np.float32, copy=False)

    def trajectory_inputs(self, trajs: Sequence[Trajectory] | np.ndarray) -> np.ndarray:
        """Raw trajectories (or their raw (B,150) encodings) → the network's normalised (B,150) inputs."""
        if isinstance(trajs, np.ndarray):
            enc = trajs.reshape(-1, 150)
        else:
            from dme.trajectory import encode_batch

            enc = encode_batch(list(trajs))
        return self.norm.traj(enc)

    def pair_inputs(
        self,
        pair_or_points_and_tokens: Pair | tuple[np.ndarray, Sequence[str]] | None = None,
        *,
        points: np.ndarray | None = None,
        tokens: Sequence[str] | None = None,
        text: str | None = None,
        scene_points: np.ndarray | None = None,
        sensor_origin: np.ndarray | None = None,
        grid: np.ndarray | None = None,
        scene: Scene | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """(1, D_p), (1, lang_dim) network inputs, built as in training.

        Accepts a :class:`Pair` (its grid or part points; for scenes pass ``scene_points``/``sensor_origin``,
        part frame), a ``(points, tokens)`` tuple, or keywords (``points``/``grid`` and ``tokens``/``text``).
        ``scene_points`` are the scene's other points and ``sensor_origin`` the camera, both in the part frame;
        or pass the :class:`Scene` (scene frame, labelled) with a Pair, as training did when
        ``config.train.use_scene`` (the training inputs of a synthetic pair = ``pair_inputs(pair, scene=...)``).
        """
        from dme.grids import coarse_grid, compact_grids
        from dme.language import tokenize
        from dme.language_encoder import instruction_text

        encoder_texts: list[str] | None = None  # keywords/tuple: the tokens joined (the service's request text)

        if isinstance(pair_or_points_and_tokens, Pair):
            pair = pair_or_points_and_tokens
            tokens = pair.instruction.tokens
            encoder_texts = [instruction_text(pair.instruction)]
            if self.norm.pc_features == "coarse" or pair.part is None:
                raw = raw_pc_feature(None, pair, self.norm.pc_features, use_scene=False)
            else:
                if scene is not None:
                    scene_points, sensor_origin = scene_context(scene, pair)
                raw = compact_grids(pair.part.points, scene_points, sensor_origin)
        else:
            if pair_or_points_and_tokens is not None:
                points, tokens = pair_or_points_and_tokens
            if tokens is None:
                if text is None:
                    raise ValueError("pair_inputs: give tokens or text")
                tokens = tokenize(text)
            if grid is not None:
                raw = np.asarray(grid, np.float32).reshape(-1)
            elif points is None:
                raise ValueError("pair_inputs: give a Pair, points or a grid")
            elif self.norm.pc_features == "coarse":
                raw = coarse_grid(np.asarray(points)).reshape(-1)
            else:
                raw = compact_grids(np.asarray(points), scene_points, sensor_origin)
        want = self.config.model.pc_dim
        if raw.size != want:
            raise ValueError(f"pair_inputs: point-cloud input has {raw.size} values, the model expects {want}")
        pc = self.norm.pc(raw.reshape(1, -1))
        return pc, self.language_inputs([list(tokens)], encoder_texts)


def load_checkpoint(directory: str | Path, precision: str = "fp32") -> LoadedModel:
    """Load a checkpoint directory written by :func:`save_checkpoint` (never unpickles); Φ_PL runs at
    ``precision`` (see :meth:`LoadedModel.set_precision`)."""
    path = Path(directory)
    missing = [f for f in FILES if not (path / f).is_file()]
    if missing:
        raise FileNotFoundError(f"{path}: not a DME checkpoint (missing {', '.join(missing)})")
    config = RunConfig.from_json((path / "config.json").read_text())
    vocab = Vocabulary.from_json((path / "vocab.json").read_text())
    norm = Normalization.from_json((path / "normalization.json").read_text())
    meta = json.loads((path / "meta.json").read_text())
    language = config.model.language  # config.json files from before model.language load as "bow"
    want = language_dim(language, len(vocab))
    if want != config.model.lang_dim:
        raise ValueError(
            f"{path}: vocab.json has {len(vocab)} words, so model.language={language} means a language input of "
            f"{want}, but config says lang_dim {config.model.lang_dim}"
        )
    encoder = encoder_id(language)
    if meta.get("language_encoder") != encoder:
        raise ValueError(
            f"{path}: trained with language encoder {meta.get('language_encoder')!r}, this code has {encoder!r} "
            f"(model.language={language})"
        )
    if encoder is not None:  # load the encoder now (checked, ~10 s) rather than on the first request
        from dme.language_encoder import get_encoder

        get_encoder()
    net = _build_network(config)
    net.load_state_dict(load_file(str(path / "model.safetensors")), strict=True)
    net.eval()
    model = LoadedModel(net, config, vocab, norm, meta, path)
    model.set_precision(precision)
    return model
