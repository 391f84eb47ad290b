"""Progress in logs (dme/utils/progress.py ``progress_for_logs``): when stderr is not a terminal, tqdm bars become whole
lines, at most one per interval plus each bar's final state; other stderr text passes through; every entry
point installs it.

    pytest tests/test_cli_progress.py
"""

from __future__ import annotations

import io
import os
import subprocess
import sys
from pathlib import Path

import pytest
from tqdm import tqdm

import dme.cli
import dme.commands.external
from dme.utils.progress import LogProgress, progress_for_logs

REPO = Path(__file__).resolve().parents[1]


class Clock:
    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


def test_redraws_become_throttled_lines_with_the_final_state() -> None:
    out, clock = io.StringIO(), Clock()
    log = LogProgress(out, interval_s=10.0, clock=clock)
    log.write("loading dataset\n")
    bar = tqdm(total=100, desc="fine-tune", file=log, mininterval=0, miniters=1, ncols=80)
    for i in range(100):
        clock.t += 1.0  # one simulated second per step: a line every 10 steps
        bar.update(1)
        if i == 49:
            bar.set_postfix(loss="0.123")
            log.write("a warning in the middle\n")
    bar.close()
    log.write("done\n")
    lines = out.getvalue().splitlines()
    assert "\r" not in out.getvalue()
    assert lines[0] == "loading dataset" and lines[-1] == "done" and "a warning in the middle" in lines
    bars = [ln for ln in lines if ln.startswith("fine-tune")]
    assert 10 <= len(bars) <= 12  # 100 s at one line per 10 s (+ the start and the final state), not 100
    assert "100/100" in bars[-1] and "loss=0.123" in bars[-1]
    assert all(ln.strip() for ln in lines)  # no blank lines from cleared bars or padding


def test_a_bar_that_clears_itself_still_logs_its_last_state() -> None:
    out, clock = io.StringIO(), Clock()
    log = LogProgress(out, interval_s=60.0, clock=clock)
    for _ in tqdm(range(50), desc="epochs", file=log, mininterval=0, miniters=1, leave=False):
        clock.t += 0.1
    lines = out.getvalue().splitlines()
    assert len(lines) == 2 and "0/50" in lines[0] and "50/50" in lines[1], lines  # its start and its end


def test_not_installed_on_a_terminal(monkeypatch: pytest.MonkeyPatch) -> None:
    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    tty = Tty()
    monkeypatch.setattr(sys, "stderr", tty)
    assert progress_for_logs() is False and sys.stderr is tty


def test_real_bar_in_a_piped_process() -> None:
    code = (
        "import importlib.util, sys, time\n"
        "from dme.utils.progress import progress_for_logs\n"
        "progress_for_logs()\n"
        "spec = importlib.util.find_spec('dme.utils.progress')\n"  # a second copy, as `python -m` of a module has
        "twin = importlib.util.module_from_spec(spec); spec.loader.exec_module(twin)\n"
        "first = sys.stderr\n"
        "assert twin.progress_for_logs() and sys.stderr is first\n"
        "from tqdm import tqdm\n"
        "bar = tqdm(range(60), desc='train')\n"
        "print(bar.mininterval, bar.pos)\n"
        "for _ in bar:\n"
        "    time.sleep(0.05)\n"
    )
    env = {**os.environ, "DME_PROGRESS_INTERVAL_S": "0.6", "PYTHONPATH": str(REPO)}
    for k in ("TQDM_MININTERVAL", "TQDM_MAXINTERVAL", "TQDM_POSITION"):
        env.pop(k, None)
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60, check=True)
    assert r.stdout.split() == ["0.2", "0"]  # TQDM_MININTERVAL = interval / 3 reached tqdm's defaults
    lines = r.stderr.splitlines()
    assert "\r" not in r.stderr and all(ln.startswith("train") for ln in lines), r.stderr
    assert 2 <= len(lines) <= 8  # ~3 s of progress at one line per 0.6 s, not one per 0.1-s redraw
    assert "60/60" in lines[-1]


@pytest.mark.parametrize("entry", ["dme", "build-index", "serve"])
def test_every_entry_point_installs_it(monkeypatch: pytest.MonkeyPatch, entry: str) -> None:
    import index_builder.cli
    import service.cli

    for k in ("TQDM_MININTERVAL", "TQDM_MAXINTERVAL", "TQDM_POSITION"):
        monkeypatch.setenv(k, os.environ.get(k, "1"))  # restored afterwards
    monkeypatch.setattr(sys, "stderr", io.StringIO())
    monkeypatch.setattr(index_builder.cli, "run", lambda args: 0)
    monkeypatch.setattr(service.cli, "run", lambda args: 0)
    execs: list[list[str]] = []
    monkeypatch.setattr(dme.commands.external.os, "execv", lambda path, argv: execs.append(argv))
    if entry == "dme":
        assert dme.cli.main(["serve", "--port", "1"]) == 0
        assert execs == [[sys.executable, "-m", "service", "--port", "1"]]  # its own process: dme never imports it
    elif entry == "build-index":
        assert index_builder.cli.build_index_main(["--checkpoint", "c", "--out", "o"]) == 0
    else:
        assert service.cli.serve_main([]) == 0
    assert isinstance(sys.stderr, LogProgress)
    wrapped = sys.stderr
    assert progress_for_logs() is True and sys.stderr is wrapped  # idempotent: never wrapped twice
