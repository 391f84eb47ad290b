"""DME_EMBED_PRECISION: read by the settings, applied to each loaded model, shown by /v1/index, refused clearly
where the model or the CPU cannot run it (the artifact is not served, /readyz says why)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient
from pydantic import ValidationError

from dme.language import Vocabulary
from dme.model.checkpoint import LoadedModel, bf16_supported
from dme.model.config import ModelConfig, RunConfig
from dme.model.inputs import Normalization
from dme.model.network import DMENetwork
from index_builder.artifact import Artifact, ArtifactError
from index_builder.testing import LINEAR_LOADER, load_linear_model
from service.config import Settings
from service.main import create_app
from service.state import ArtifactHolder, apply_precision


def test_settings_read_the_variable(monkeypatch: pytest.MonkeyPatch) -> None:
    assert Settings().embed_precision == "fp32"
    monkeypatch.setenv("DME_EMBED_PRECISION", "int8")
    assert Settings().embed_precision == "int8"
    monkeypatch.setenv("DME_EMBED_PRECISION", "fp16")
    with pytest.raises(ValidationError, match="embed_precision"):
        Settings()


def _random_model() -> LoadedModel:
    cfg = RunConfig()
    norm = Normalization("compact", 1.0, np.zeros(150, np.float32), np.ones(150, np.float32))
    vocab = Vocabulary(("<unk>", *(f"w{i}" for i in range(cfg.model.lang_dim - 1))))
    return LoadedModel(DMENetwork(ModelConfig()).eval(), cfg, vocab, norm, {}, Path("."))


@pytest.mark.parametrize("precision", ["fp32", "bf16", "int8"])
def test_apply_precision_to_a_dme_model(precision: str) -> None:
    art = Artifact(path=Path("x"), manifest={}, library=None, index=None, model=_random_model())  # type: ignore[arg-type]
    if precision == "bf16" and not bf16_supported():
        with pytest.raises(ArtifactError, match="no native bfloat16"):
            apply_precision(art, precision)
        return
    apply_precision(art, precision)
    assert art.model.precision == precision and art.extras["embed_precision"] == precision


def test_stand_in_model_serves_fp32_and_refuses_int8(artifacts: dict[str, Path]) -> None:
    art = ArtifactHolder(load_linear_model).load_sync(artifacts["a"])
    assert art.extras["embed_precision"] == "fp32"
    with pytest.raises(ArtifactError, match="no reduced-precision mode"):
        ArtifactHolder(load_linear_model, "int8").load_sync(artifacts["a"])


def test_index_route_shows_the_precision_and_readyz_the_refusal(artifacts: dict[str, Path]) -> None:
    settings = Settings(artifact=str(artifacts["a"]), model_loader=LINEAR_LOADER)
    with TestClient(create_app(settings)) as c:
        assert c.get("/v1/index").json()["embed_precision"] == "fp32"
    refused = Settings(artifact=str(artifacts["a"]), model_loader=LINEAR_LOADER, embed_precision="int8")
    with TestClient(create_app(refused)) as c:
        r = c.get("/readyz")
        assert r.status_code == 503 and "DME_EMBED_PRECISION=int8" in r.json()["detail"]
