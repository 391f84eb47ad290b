"""Service settings: one ``Settings`` object, read from ``DME_*`` environment variables (or a ``.env`` file).

    DME_ARTIFACT=artifacts/default DME_PORT=8000 python -m service

| variable | default | meaning |
|---|---|---|
| ``DME_ARTIFACT`` | ``artifacts/default`` | artifact directory (from ``dme build-index``) |
| ``DME_HOST`` / ``DME_PORT`` | ``0.0.0.0`` / ``8000`` | listen address |
| ``DME_MAX_BODY_BYTES`` | 64 MiB | request bodies above this are refused with 413 before being read whole |
| ``DME_BODY_TIMEOUT_S`` | 30 | a request body not received whole within this many seconds → 408 (slow clients) |
| ``DME_HEADER_TIMEOUT_S`` | 10 | a connection without a whole request head this long is closed (408; service.server) |
| ``DME_WORKERS`` | 1 | uvicorn worker processes (each its own model and index; ``/metrics`` sums them) |
| ``DME_RELOAD_POLL_S`` | 0.2 | several workers: how often each checks for a published artifact (service.reload_sync) |
| ``DME_RELOAD_TIMEOUT_S`` | 120 | several workers: how long a reload waits for every worker to serve the new artifact |
| ``DME_MAX_POINTS`` | 2,000,000 | points per cloud (scene or part); more → 413 |
| ``DME_TOP_K_CAP`` | 10 | largest ``k`` a request may ask for (422 above) |
| ``DME_TORCH_THREADS`` / ``DME_FAISS_THREADS`` | 1 / 1 | intra-op threads, pinned at start-up |
| ``DME_EMBED_PRECISION`` | ``fp32`` | query embedding (Φ_PL): ``fp32``, ``bf16`` or ``int8``; library stays fp32 (*) |
| ``DME_SEGMENTATION_WORKERS`` | 1 | threads for segmentation and input preparation (requests at once) |
| ``DME_SEGMENTATION_THREADS`` | 0 | Open3D's threads within one segmentation; 0 = the CPUs this process may use |
| ``DME_INLINE_PART_POINTS`` | 4,096 | parts of at most this many points get their grids on the event loop (**) |
| ``DME_BATCH_MAX_SIZE`` / ``DME_BATCH_MAX_DELAY_MS`` | 64 / 2.0 | micro-batching: max batch, max wait (ms) |
| ``DME_MAX_QUEUE`` | 2 × batch max size | inference requests in flight per worker; more → 429 + ``Retry-After`` |
| ``DME_MAX_SCENE_QUEUE`` | 4 × segmentation workers | of those, scene requests (segmentation: the slow step) |
| ``DME_MAX_WAIT_MS`` | 25 | also 429 when the estimated wait in the queue exceeds it (service.admission); 0 = off |
| ``DME_RETRY_AFTER_S`` | 1 | the ``Retry-After`` of a shed request (seconds) |
| ``DME_WAYPOINT_SPEED_M_S`` | 0.1 | waypoint timing (``time_from_start``): translation speed, m/s |
| ``DME_WAYPOINT_ANGULAR_SPEED_RAD_S`` | 0.5 | waypoint timing: rotation speed, rad/s |
| ``DME_GRIPPER_CHANGE_S`` | 0.5 | waypoint timing: seconds added where the gripper state changes |
| ``DME_MBR_TEMPERATURE`` | 0.25 | ``decode=mbr``: temperature of the consensus weights (service.decoding) |
| ``DME_DECODE`` | ``argmax`` | decoding of a request that does not ask (``argmax``; ``mbr`` needs the DTW matrix) |
| ``DME_REFINE`` | ``none`` | scene route: pose refinement a request gets unless it asks (``none`` or ``icp``) |
| ``DME_FIT_GRASP`` | false | scene route: fit each trajectory to the segment (a turn about the part's axis) |
| ``DME_LANG_FUSION`` | 0 | language-fusion weight of a request that does not ask (index_builder.language_fusion) |
| ``DME_FUSION_LANGUAGE`` | ``bow`` | its instruction similarity: ``bow``, ``minilm`` (the encoder) or ``both`` |
| ``DME_MOTION_INTENT`` | 0 | motion-intent weight of a request that does not ask (index_builder.motion_intent) |
| ``DME_LOG_LEVEL`` / ``DME_ACCESS_LOG`` | ``info`` / true | log level; an access line per request (request id) |
| ``DME_API_KEY`` | unset | when set, inference routes need header ``X-API-Key`` |
| ``DME_ADMIN_API_KEY`` | unset | admin routes are disabled unless set; then they need ``X-API-Key`` |
| ``DME_CORS_ORIGINS`` | ``[]`` | JSON list of allowed origins; CORS is off when empty |
| ``DME_MODEL_LOADER`` | unset | ``module:function`` loading the model dir (tests: a stand-in model) |
| ``DME_ENVIRONMENT`` | ``development`` | ``production`` refuses a wildcard CORS origin with an API key |

(*) ``bf16`` only on CPUs with native bfloat16 (AVX512-BF16 / AMX), ``int8`` = torch dynamic quantisation; a
precision the CPU or the model cannot run refuses the artifact (``/readyz`` says why), never a silent fallback.
``/v1/index`` shows the precision in use. Agreement with fp32 and speed: docs/benchmarks.md, "Inference speed".

(**) a small part's inputs cost less than handing them to a thread (and taking the GIL back) does
(docs/benchmarks.md, "Service load"); larger parts and scene steps use the worker threads; 0 = always the threads.
"""

from __future__ import annotations

import os
from typing import Literal

from pydantic import Field, SecretStr, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from dme.evaluation.decoding import DEFAULT_MBR_TEMPERATURE
from dme.evaluation.fusion import MAX_LANG_FUSION
from index_builder.motion_intent import MAX_MOTION_INTENT


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="DME_", env_file=".env", extra="ignore")

    artifact: str = "artifacts/default"
    host: str = "0.0.0.0"
    port: int = Field(8000, ge=0, le=65535)
    environment: Literal["development", "production"] = "development"
    max_body_bytes: int = Field(64 * 1024 * 1024, ge=1024)
    body_timeout_s: float = Field(30.0, gt=0.0)
    header_timeout_s: float = Field(10.0, gt=0.0)
    workers: int = Field(1, ge=1, le=64)  # uvicorn worker processes (each loads its own model and index)
    reload_poll_s: float = Field(0.2, gt=0.0)  # service.reload_sync: a stat of the published artifact this often
    reload_timeout_s: float = Field(120.0, gt=0.0)  # a reload waits at most this long for every worker
    max_points: int = Field(2_000_000, ge=1)
    top_k_cap: int = Field(10, ge=1, le=1000)
    torch_threads: int = Field(1, ge=1)
    faiss_threads: int = Field(1, ge=1)
    embed_precision: Literal["fp32", "bf16", "int8"] = "fp32"  # dme.model.checkpoint.PRECISIONS
    segmentation_workers: int = Field(1, ge=1)
    segmentation_threads: int = Field(0, ge=0)  # Open3D threads per segmentation; 0 = the usable CPUs

    inline_part_points: int = Field(4096, ge=0)
    batch_max_size: int = Field(64, ge=1)
    batch_max_delay_ms: float = Field(2.0, ge=0.0)
    max_queue: int | None = Field(None, ge=1)  # default 2 × batch_max_size (see queue_limits)
    max_scene_queue: int | None = Field(None, ge=1)  # default 4 × segmentation_workers
    max_wait_ms: float = Field(25.0, ge=0.0)  # service.admission: estimated-wait budget; 0 = caps only
    retry_after_s: int = Field(1, ge=1)
    waypoint_speed_m_s: float = Field(0.1, gt=0.0)  # service.frames.time_from_start
    waypoint_angular_speed_rad_s: float = Field(0.5, gt=0.0)
    gripper_change_s: float = Field(0.5, ge=0.0)
    mbr_temperature: float = Field(DEFAULT_MBR_TEMPERATURE, gt=0.0)  # decode=mbr (service.decoding)
    decode: Literal["argmax", "mbr"] = "argmax"  # the default of a request that does not ask (service.decoding)
    refine: Literal["none", "icp"] = "none"  # scene route default (service.execution, index_builder.scene_path)
    fit_grasp: bool = False  # scene route: dme.geometry.grasp_fit on every hit (service.execution)
    lang_fusion: float = Field(0.0, ge=0.0, le=MAX_LANG_FUSION)  # default weight (index_builder.language_fusion)
    fusion_language: Literal["bow", "minilm", "both"] = "bow"
    motion_intent: float = Field(0.0, ge=0.0, le=MAX_MOTION_INTENT)  # index_builder.motion_intent
    api_key: SecretStr | None = None
    admin_api_key: SecretStr | None = None
    cors_origins: list[str] = Field(default_factory=list)
    log_level: str = "info"
    access_log: bool = True  # one INFO line per request on the "dme.access" logger, with its request id
    model_loader: str | None = None  # "module:function" taking the model dir; default dme.model.checkpoint

    def open3d_threads(self) -> int:
        """Open3D's threads per segmentation: ``segmentation_threads``, or the CPUs this process may run on."""
        if self.segmentation_threads:
            return self.segmentation_threads
        return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1

    def queue_limits(self) -> tuple[int, int]:
        """(inference requests, scene requests) admitted in flight per worker before 429s: two full micro-batches
        (one running, one filling) and four scenes per segmentation thread, unless set."""
        total = self.max_queue if self.max_queue is not None else 2 * self.batch_max_size
        scene = self.max_scene_queue if self.max_scene_queue is not None else 4 * self.segmentation_workers
        return total, min(scene, total)

    @model_validator(mode="after")
    def _safe(self) -> Settings:
        if self.environment == "production" and "*" in self.cors_origins:
            raise ValueError("DME_CORS_ORIGINS: a wildcard origin is refused in production; list the origins")
        for name in ("api_key", "admin_api_key"):
            key = getattr(self, name)
            if key is not None and len(key.get_secret_value()) < 8:
                raise ValueError(f"DME_{name.upper()}: use at least 8 characters")
        return self
