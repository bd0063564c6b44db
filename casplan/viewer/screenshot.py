"""Screenshots of a viewer page through headless Chromium and the DevTools protocol.

``chromium --headless --screenshot`` fires on page load, before the scene arrives over the
websocket, and gives a blank page. Instead: start Chromium with a DevTools port, navigate to the
page, wait (by a cheap script, no frame drawn) until viser's canvas has faded in — it stays
translucent until the scene and its environment map have arrived — then take screenshots until
two in a row agree and are not blank, up to a timeout.

Why a picture takes seconds: WebGL runs on SwiftShader, a CPU rasterizer, and every
``Page.captureScreenshot`` draws a frame — about 1 s for the PR2 with its ten faint ghosts
(28 k triangles each, alpha-blended) at 1400 × 900 on an idle 2-core machine, 5–15 s when the
machine is loaded. The old loop compared pairs of screenshots from the start and so drew many
such frames; waiting on the canvas's opacity first draws two or three. WebGL runs on
SwiftShader (``--enable-unsafe-swiftshader``); the flags that silence background networking
keep Chromium from calling out on a closed network.
"""

from __future__ import annotations

import base64
import io
import json
import os
import shutil
import subprocess
import tempfile
import time
import urllib.request
from pathlib import Path

import numpy as np

from casplan.errors import CasplanError

CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")
CHROMIUM_FLAGS = (
    "--headless", "--disable-gpu", "--enable-unsafe-swiftshader", "--no-sandbox",
    "--disable-quic", "--no-first-run", "--disable-background-networking",
    "--disable-component-update", "--disable-sync", "--hide-scrollbars", "--mute-audio",
)
HIDE_TOASTS = ".mantine-Notifications-root, .mantine-Notification-root {display: none !important}"
"""CSS that hides viser's toasts (the software-WebGL notice) in pictures."""
MIN_CONTENT = 0.01
"""Fraction of pixels that must differ from the background for a non-blank picture."""
DEFAULT_WAIT = 120.0
"""Seconds a render waits for the scene before giving up (``casplan render --wait``)."""


def find_chromium() -> str | None:
    """Path of a Chromium binary: ``$CASPLAN_CHROMIUM`` or the first on PATH, else None."""
    explicit = os.environ.get("CASPLAN_CHROMIUM")
    if explicit:
        return explicit if shutil.which(explicit) else None
    return next((p for p in map(shutil.which, CHROMIUM_NAMES) if p), None)


def content_fraction(image: np.ndarray, tolerance: int = 24) -> float:
    """Fraction of pixels of an (H, W, 3) image that differ from its background.

    The background is the most common colour of the image's border.
    """
    img = np.asarray(image, int)[..., :3]
    border = np.concatenate([img[0], img[-1], img[:, 0], img[:, -1]])
    colors, counts = np.unique(border, axis=0, return_counts=True)
    background = colors[np.argmax(counts)]
    return float((np.abs(img - background).sum(-1) > tolerance).mean())


def decode_png(data: bytes) -> np.ndarray:
    """(H, W, 3) uint8 pixels of PNG bytes."""
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))


class _DevTools:
    """A minimal synchronous DevTools-protocol client over one page's websocket."""

    def __init__(self, ws_url: str) -> None:
        from websockets.sync.client import connect

        self._ws = connect(ws_url, max_size=None, open_timeout=10)
        self._id = 0
        self.events: list[str] = []
        """Names of the events received so far (``Page.loadEventFired`` …)."""

    def _receive(self, deadline: float) -> dict:
        message = json.loads(self._ws.recv(timeout=max(deadline - time.monotonic(), 0.01)))
        if "method" in message:
            self.events.append(message["method"])
        return message

    def call(self, method: str, timeout: float = 30.0, **params) -> dict:
        self._id += 1
        self._ws.send(json.dumps({"id": self._id, "method": method, "params": params}))
        deadline = time.monotonic() + timeout
        while True:
            message = self._receive(deadline)
            if message.get("id") == self._id:
                if "error" in message:
                    raise CasplanError(f"chromium: {method} failed: {message['error']}")
                return message.get("result", {})

    def wait_event(self, method: str, timeout: float = 30.0) -> None:
        """Wait until the event ``method`` has arrived (now or before)."""
        deadline = time.monotonic() + timeout
        while method not in self.events:
            self._receive(deadline)

    def close(self) -> None:
        self._ws.close()


class Chromium:
    """Headless Chromium with a DevTools port, as a context manager.

    Args:
        width: Viewport width [px].
        height: Viewport height [px].
        binary: The Chromium executable (default: :func:`find_chromium`).

    Raises:
        CasplanError: No Chromium, or it did not start.
    """

    def __init__(self, width: int = 1280, height: int = 800, binary: str | None = None) -> None:
        found = binary or find_chromium()
        if found is None:
            raise CasplanError("no Chromium found: install it (apt-get install chromium) or "
                               "set CASPLAN_CHROMIUM to its path")
        self.binary: str = found
        self.width, self.height = width, height
        self._profile = tempfile.mkdtemp(prefix="casplan-chromium-")
        self._proc: subprocess.Popen | None = None
        self.page: _DevTools | None = None

    def __enter__(self) -> Chromium:
        self._proc = subprocess.Popen(
            [self.binary, *CHROMIUM_FLAGS, f"--user-data-dir={self._profile}",
             "--remote-debugging-port=0", f"--window-size={self.width},{self.height}",
             "about:blank"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            self.page = _DevTools(self._page_socket())
            self.page.call("Emulation.setDeviceMetricsOverride", width=self.width,
                           height=self.height, deviceScaleFactor=1, mobile=False)
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def _page_socket(self, timeout: float = 15.0) -> str:
        """The page's DevTools websocket; the port is the one Chromium chose and wrote to
        ``DevToolsActivePort`` in its profile (so parallel runs never share a port)."""
        deadline, active = time.monotonic() + timeout, Path(self._profile) / "DevToolsActivePort"
        while time.monotonic() < deadline:
            if self._proc is not None and self._proc.poll() is not None:
                raise CasplanError(f"chromium exited at start (code {self._proc.returncode})")
            try:
                port = int(active.read_text().split()[0])
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/json", timeout=1) as r:
                    pages = [t for t in json.load(r) if t.get("type") == "page"]
                if pages:
                    return pages[0]["webSocketDebuggerUrl"]
            except (OSError, ValueError, IndexError):
                pass
            time.sleep(0.1)
        raise CasplanError(f"chromium did not open its DevTools port within {timeout:.0f} s")

    def __exit__(self, *exc) -> None:
        if self.page is not None:
            self.page.close()
        if self._proc is not None and self._proc.poll() is None:
            self._proc.terminate()
            try:
                self._proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait()
        shutil.rmtree(self._profile, ignore_errors=True)

    @property
    def tab(self) -> _DevTools:
        """The page's DevTools connection (open once the browser is entered)."""
        if self.page is None:
            raise CasplanError("Chromium is not running: use it in a with block")
        return self.page

    def open(self, url: str, hide_toasts: bool = True) -> None:
        """Navigate to ``url``; with ``hide_toasts``, viser's notifications are hidden."""
        self.tab.call("Page.enable")
        if hide_toasts:
            script = (f"document.addEventListener('DOMContentLoaded', () => {{"
                      f"const s = document.createElement('style'); s.textContent = "
                      f"{json.dumps(HIDE_TOASTS)}; document.head.appendChild(s); }});")
            self.tab.call("Page.addScriptToEvaluateOnNewDocument", source=script)
        self.tab.call("Page.navigate", url=url)
        self.tab.wait_event("Page.loadEventFired")

    def screenshot(self) -> bytes:
        """PNG bytes of the viewport now."""
        data = self.tab.call("Page.captureScreenshot", timeout=60.0, format="png")["data"]
        return base64.b64decode(data)

    def canvas_opacity(self) -> float:
        """The effective opacity of the page's WebGL canvas: its own times its ancestors' (0
        when there is none yet).

        viser keeps the scene translucent until the environment map has loaded, then fades it
        in over a few frames; 1 means the scene is drawn at full strength. The scene's canvas is
        the largest one, and it fills at least half the page's width (smaller canvases, such as
        the axes gizmo, do not count).
        """
        expression = ("(() => { const cs = [...document.querySelectorAll('canvas')]; "
                      "if (!cs.length) return 0; "
                      "const c = cs.reduce((a, b) => a.width * a.height >= b.width * b.height "
                      "? a : b); if (c.clientWidth < innerWidth / 2) return 0; "
                      "let o = 1; for (let e = c; e; e = e.parentElement) "
                      "o *= Number(getComputedStyle(e).opacity); return o; })()")
        result = self.tab.call("Runtime.evaluate", expression=expression, returnByValue=True)
        return float(result.get("result", {}).get("value", 0.0))

    def wait_for_scene(self, timeout: float = DEFAULT_WAIT, interval: float = 0.25,
                       min_content: float = MIN_CONTENT, settle: float = 0.5) -> bytes:
        """The PNG of the scene once drawn: the canvas opaque (polled by a script, which draws
        no frame), then screenshots until two in a row agree and are not blank.

        Raises:
            CasplanError: When the scene has not rendered within ``timeout`` [s].
        """
        deadline, fraction = time.monotonic() + timeout, 0.0
        while self.canvas_opacity() < 1.0:
            if time.monotonic() >= deadline:
                raise CasplanError(f"the scene did not appear within {timeout:.0f} s (the "
                                   "viewer's canvas stayed translucent); try a longer --wait")
            time.sleep(interval)
        time.sleep(settle)
        previous: np.ndarray | None = None
        while time.monotonic() < deadline:
            png = self.screenshot()
            image = decode_png(png)
            fraction = content_fraction(image)
            if (fraction >= min_content and previous is not None
                    and previous.shape == image.shape
                    and np.abs(previous.astype(int) - image).mean() < 0.2):
                return png
            previous = image if fraction >= min_content else None
            time.sleep(interval)
        raise CasplanError(f"the scene did not render within {timeout:.0f} s "
                           f"({fraction:.1%} of the pixels differ from the background); try a "
                           "longer --wait")


def screenshot(url: str, out: str | Path | None = None, width: int = 1280, height: int = 800,
               timeout: float = DEFAULT_WAIT) -> bytes:
    """A PNG of the page at ``url`` once its scene has rendered; written to ``out`` if given."""
    with Chromium(width, height) as browser:
        browser.open(url)
        png = browser.wait_for_scene(timeout)
    if out is not None:
        Path(out).write_bytes(png)
    return png
