"""The layering holds: no import cycle and no upward import in dme / index_builder / service / dme_client
(``scripts/import_graph.py``)."""

from __future__ import annotations

import importlib.util
import sys
import textwrap
from pathlib import Path
from types import ModuleType

ROOT = Path(__file__).resolve().parent.parent


def _graph() -> ModuleType:
    spec = importlib.util.spec_from_file_location("import_graph", ROOT / "scripts" / "import_graph.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules["import_graph"] = mod  # dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


def test_project_has_no_cycle_and_no_upward_import() -> None:
    text, problems = _graph().report()
    assert problems == 0, text


def _write(root: Path, files: dict[str, str]) -> None:
    for rel, body in files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(textwrap.dedent(body))


def test_checker_finds_a_lazy_cycle_and_a_relative_import(tmp_path: Path) -> None:
    g = _graph()
    _write(
        tmp_path,
        {
            "dme/__init__.py": "",
            "dme/a.py": "from . import b\n",
            "dme/b.py": "def f():\n    from dme.a import x\n",
            "dme/c.py": "import dme.a\n",
        },
    )
    modules = g.discover({"dme": tmp_path / "dme"})
    edges = g.edges(modules)
    assert g.cycles(modules, edges) == [["dme.a", "dme.b"]]
    lazy = {(e.src, e.dst): e.lazy for e in edges}
    assert lazy == {("dme.a", "dme.b"): False, ("dme.b", "dme.a"): True, ("dme.c", "dme.a"): False}


def test_checker_finds_upward_and_by_name_imports(tmp_path: Path) -> None:
    g = _graph()
    _write(
        tmp_path / "core",
        {
            "dme/__init__.py": "",
            "dme/cli.py": "from dme.commands import train\n",
            "dme/commands/__init__.py": "",
            "dme/commands/train.py": "",
            "dme/model.py": "def f():\n    from dme.commands.train import run\n",
            "dme/run.py": 'import importlib\nimportlib.import_module("service.main")\n',
        },
    )
    _write(tmp_path / "svc", {"service/__init__.py": "", "service/main.py": ""})
    modules = g.discover({"dme": tmp_path / "core" / "dme", "service": tmp_path / "svc" / "service"})
    bad = {(e.src, e.dst) for e in g.upward(g.edges(modules))}
    assert bad == {("dme.model", "dme.commands.train"), ("dme.run", "service.main")}
