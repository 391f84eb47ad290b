"""A headless Chromium driven over the Chrome DevTools Protocol (CDP), for the viewer's browser tests and the
docs screenshot. The browser is the system one (Debian: ``apt-get install -y chromium``; or ``$DME_CHROMIUM``);
nothing is downloaded. Needs the ``websockets`` package (dev extra).

    with Chromium() as browser:
        page = browser.page(width=1200, height=800)
        page.goto("http://127.0.0.1:8000/ui/")
        page.set_files("input[name=file]", ["scene.ply"])
        page.evaluate("document.getElementById('send').click()")
        page.wait_for("document.body.dataset.state === 'done'", timeout_s=30)
        png = page.screenshot()
"""

from __future__ import annotations

import base64
import contextlib
import itertools
import json
import os
import shutil
import subprocess
import tempfile
import time
import urllib.request
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

CANDIDATES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")


class BrowserError(RuntimeError):
    pass


def find_chromium() -> str | None:
    """The browser executable: ``$DME_CHROMIUM``, else the first of :data:`CANDIDATES` on the PATH."""
    given = os.environ.get("DME_CHROMIUM")
    if given:
        return given if Path(given).exists() else shutil.which(given)
    return next((p for p in map(shutil.which, CANDIDATES) if p), None)


class Page:
    """One tab, over its own CDP websocket."""

    def __init__(self, ws_url: str) -> None:
        from websockets.sync.client import connect

        self._stack = contextlib.ExitStack()
        self.ws = self._stack.enter_context(connect(ws_url, max_size=None, open_timeout=10))
        self.ids = itertools.count(1)
        self.console: list[str] = []  # console messages and uncaught exceptions, for error reports

    def send(self, method: str, timeout_s: float = 30.0, **params: Any) -> dict[str, Any]:
        """One CDP command; returns its result (events that arrive meanwhile go to :attr:`console`)."""
        rid = next(self.ids)
        self.ws.send(json.dumps({"id": rid, "method": method, "params": params}))
        deadline = time.monotonic() + timeout_s
        while True:
            msg = json.loads(self.ws.recv(timeout=max(0.01, deadline - time.monotonic())))
            if msg.get("id") == rid:
                if "error" in msg:
                    raise BrowserError(f"{method}: {msg['error'].get('message')}")
                return msg.get("result", {})
            self._event(msg)

    def _event(self, msg: dict[str, Any]) -> None:
        method, p = msg.get("method"), msg.get("params", {})
        if method == "Runtime.consoleAPICalled":
            self.console.append(
                f"console.{p.get('type')}: "
                + " ".join(str(a.get("value", a.get("description"))) for a in p.get("args", []))
            )
        elif method == "Runtime.exceptionThrown":
            d = p.get("exceptionDetails", {})
            self.console.append(f"exception: {d.get('exception', {}).get('description') or d.get('text')}")

    def evaluate(self, expression: str, timeout_s: float = 30.0) -> Any:
        """The value of a JavaScript expression (promises awaited); a thrown error raises :class:`BrowserError`."""
        r = self.send("Runtime.evaluate", timeout_s, expression=expression, returnByValue=True, awaitPromise=True)
        if "exceptionDetails" in r:
            d = r["exceptionDetails"]
            raise BrowserError(f"{expression[:80]}: {d.get('exception', {}).get('description') or d.get('text')}")
        return r.get("result", {}).get("value")

    def goto(self, url: str, timeout_s: float = 30.0) -> None:
        self.send("Page.navigate", timeout_s, url=url)
        self.wait_for("document.readyState === 'complete'", timeout_s)

    def wait_for(self, condition: str, timeout_s: float = 30.0, poll_s: float = 0.1) -> None:
        """Until the JavaScript ``condition`` is true; :class:`BrowserError` with the page's console after."""
        deadline = time.monotonic() + timeout_s
        while not self.evaluate(f"Boolean({condition})"):
            if time.monotonic() > deadline:
                raise BrowserError(f"not true after {timeout_s} s: {condition}; console: {self.console[-10:]}")
            time.sleep(poll_s)

    def set_files(self, selector: str, paths: Sequence[str | Path]) -> None:
        """Put files in an ``<input type=file>`` (as if picked; its change event fires)."""
        root = self.send("DOM.getDocument")["root"]["nodeId"]
        node = self.send("DOM.querySelector", nodeId=root, selector=selector)["nodeId"]
        if not node:
            raise BrowserError(f"no element {selector!r}")
        self.send("DOM.setFileInputFiles", nodeId=node, files=[str(Path(p).resolve()) for p in paths])

    def screenshot(self) -> bytes:
        """PNG of the viewport."""
        return base64.b64decode(self.send("Page.captureScreenshot", format="png")["data"])

    def close(self) -> None:
        self._stack.close()


class Chromium:
    """A headless Chromium process with a private profile; WebGL through SwiftShader (no GPU needed)."""

    def __init__(self, executable: str | None = None, timeout_s: float = 30.0) -> None:
        exe = executable or find_chromium()
        if exe is None:
            raise BrowserError(
                f"no Chromium found ({', '.join(CANDIDATES)} or $DME_CHROMIUM); apt-get install chromium"
            )
        self.executable = exe
        self.timeout_s = timeout_s
        self.profile = tempfile.mkdtemp(prefix="dme-chromium-")
        self.proc: subprocess.Popen[bytes] | None = None
        self.port = 0
        self.pages: list[Page] = []

    def __enter__(self) -> Chromium:
        args = [
            self.executable, "--headless=new", "--remote-debugging-port=0", f"--user-data-dir={self.profile}",
            "--no-first-run", "--no-default-browser-check", "--disable-extensions", "--disable-background-networking",
            "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--hide-scrollbars", "about:blank",
        ]  # fmt: skip
        if os.geteuid() == 0:  # the sandbox refuses to run as root (CI containers)
            args.insert(1, "--no-sandbox")
        log = open(Path(self.profile) / "chromium.log", "wb")
        self.proc = subprocess.Popen(args, stdout=log, stderr=log)
        active = Path(self.profile) / "DevToolsActivePort"
        deadline = time.monotonic() + self.timeout_s
        while not (active.exists() and active.read_text().count("\n") >= 1):
            if self.proc.poll() is not None or time.monotonic() > deadline:
                tail = (Path(self.profile) / "chromium.log").read_text(errors="replace")[-2000:]
                self.__exit__(None, None, None)
                raise BrowserError(f"{self.executable} did not open its DevTools port: {tail}")
            time.sleep(0.05)
        self.port = int(active.read_text().splitlines()[0])
        return self

    def _json(self, path: str, method: str = "GET") -> Any:
        req = urllib.request.Request(f"http://127.0.0.1:{self.port}{path}", method=method)
        with urllib.request.urlopen(req, timeout=10) as r:
            return json.loads(r.read())

    def page(self, width: int = 1200, height: int = 800) -> Page:
        """A new tab with a ``width``×``height`` viewport (device scale factor 1)."""
        target = self._json("/json/new?about:blank", method="PUT")
        page = Page(target["webSocketDebuggerUrl"])
        self.pages.append(page)
        page.send("Runtime.enable")
        page.send("Page.enable")
        page.send("Emulation.setDeviceMetricsOverride", width=width, height=height, deviceScaleFactor=1, mobile=False)
        return page

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        for page in self.pages:
            with contextlib.suppress(Exception):  # the browser may be gone already
                page.close()
        if self.proc is not None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        shutil.rmtree(self.profile, ignore_errors=True)


def count_color(png: bytes, rgb: tuple[int, int, int], tolerance: int = 40) -> int:
    """Pixels of a PNG within ``tolerance`` of ``rgb`` on every channel."""
    import io

    import numpy as np
    from PIL import Image

    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), np.int16)
    return int(np.all(np.abs(img - np.asarray(rgb, np.int16)) <= tolerance, axis=2).sum())
