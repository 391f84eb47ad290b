"""``dme build-index`` index options reach the build's IndexConfig (and so the manifest).

pytest tests/index_builder/test_cli_index_options.py
"""

from __future__ import annotations

import argparse
from typing import Any

import pytest

import index_builder.builder as builder
from index_builder import cli
from index_builder.faiss_index import IndexConfig


def run_cli(argv: list[str], monkeypatch: pytest.MonkeyPatch) -> IndexConfig:
    seen: dict[str, Any] = {}

    def fake_build(config: builder.BuildConfig, out: str, *a: object, **k: object) -> dict[str, Any]:
        seen["config"] = config
        return {"artifact_version": "v", "counts": {}}

    monkeypatch.setattr(builder, "build_artifact", fake_build)
    args = cli.configure(argparse.ArgumentParser()).parse_args(["--checkpoint", "ck", "--out", "o", *argv])
    assert cli.run(args) == 0
    return seen["config"].index


def test_hnsw_options_are_passed_through(monkeypatch: pytest.MonkeyPatch) -> None:
    argv = [
        "--index",
        "hnsw",
        "--hnsw-m",
        "48",
        "--ef-construction",
        "200",
        "--ef-search",
        "300",
        "--hnsw-metric",
        "ip",
    ]
    got = run_cli(argv, monkeypatch)
    assert got == IndexConfig("hnsw", hnsw_m=48, ef_construction=200, ef_search=300, hnsw_metric="ip")


def test_ivf_options_and_defaults(monkeypatch: pytest.MonkeyPatch) -> None:
    assert run_cli(["--index", "ivf", "--nlist", "4000", "--nprobe", "32"], monkeypatch) == IndexConfig(
        "ivf", nlist=4000, nprobe=32
    )
    assert run_cli([], monkeypatch) == IndexConfig()


def test_unknown_metric_is_an_argparse_error() -> None:
    with pytest.raises(SystemExit):
        cli.configure(argparse.ArgumentParser()).parse_args(["--checkpoint", "c", "--out", "o", "--hnsw-metric", "x"])
