"""``dme`` dispatches to every module of ``dme/commands`` (each registered once, each with ``add_parser`` and
``run``); ``dme build-index`` / ``dme serve`` name the missing package when their layer is not installed.

    pytest tests/test_cli_commands.py
"""

from __future__ import annotations

import importlib
import pkgutil

import pytest

import dme.cli
import dme.commands
import dme.commands.external


def test_every_command_module_is_registered() -> None:
    found = {m.name for m in pkgutil.iter_modules(dme.commands.__path__)}
    registered = [m.__name__.rsplit(".", 1)[1] for m in dme.cli.COMMANDS]
    assert sorted(registered) == sorted(found)
    for name in found:
        module = importlib.import_module(f"dme.commands.{name}")
        assert callable(module.add_parser) and callable(module.run), name


def test_each_subcommand_runs_its_own_module() -> None:
    sub = dme.cli.build_parser()._subparsers._group_actions[0]  # type: ignore[union-attr]
    runs = {name: p.get_default("_run") for name, p in sub.choices.items()}
    assert runs["train"] is dme.commands.train.run and runs["serve"] is dme.commands.external.run
    assert {"evaluate", "report", "train", "dtw-matrix", "evaluate-segmentation", "tsne", "seeds"} <= set(runs)
    assert all(callable(r) for r in runs.values())


def test_external_command_names_the_missing_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "fastapi" else real(name, *a))
    with pytest.raises(SystemExit, match=r"'fastapi' is not installed \(pip install 'dme\[service\]'\)"):
        dme.cli.main(["serve", "--port", "1"])
