"""A minimal headless Chromium driver: the DevTools protocol over a pipe (no port, no packages).

Chromium started with ``--remote-debugging-pipe`` reads DevTools commands from file descriptor
3 and writes replies and events to file descriptor 4, one JSON message per NUL-terminated
chunk. That is all a test needs to open a local page, run JavaScript in it and take
screenshots, and it needs neither a network port nor a driver package.
"""

from __future__ import annotations

import base64
import io
import json
import os
import select
import shutil
import subprocess
import tempfile
import time

import numpy as np

# Run as root in a container, without a GPU, on a closed network: without the background
# networking flags Chromium's start-up connections are refused and can stall it.
CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-default-apps",
    "--disable-extensions",
    "--mute-audio",
    "--hide-scrollbars",
    # WebGL on the CPU (SwiftShader): the page is a local file we wrote, so trusted.
    "--enable-unsafe-swiftshader",
)


def find_chromium() -> str | None:
    """The Chromium executable (Debian's ``chromium`` package), or None."""
    for name in ("chromium", "chromium-browser"):
        path = shutil.which(name)
        if path:
            return path
    return "/usr/bin/chromium" if os.path.exists("/usr/bin/chromium") else None


class HeadlessChromium:
    """``with HeadlessChromium(exe, width=800, height=600) as browser: browser.open(url) ...``"""

    def __init__(self, executable: str, *, width: int = 800, height: int = 600,
                 timeout_s: float = 60.0):
        self.executable = executable
        self.width, self.height = width, height
        self.timeout_s = timeout_s
        self._next_id = 0
        self._buffer = b""
        self._session = None
        self.proc = None

    # ------------------------------------------------------------------ lifecycle
    def __enter__(self) -> HeadlessChromium:
        self._profile = tempfile.mkdtemp(prefix="drake_rbfn_chromium_")
        to_child_r, to_child_w = os.pipe()
        from_child_r, from_child_w = os.pipe()

        def child_fds():  # runs in the child before exec: the pipe ends become fds 3 and 4
            os.dup2(to_child_r, 3)
            os.dup2(from_child_w, 4)

        self._stderr = open(os.path.join(self._profile, "chromium.log"), "wb")  # noqa: SIM115
        self.proc = subprocess.Popen(
            [self.executable, *CHROMIUM_FLAGS, f"--user-data-dir={self._profile}",
             f"--window-size={self.width},{self.height}", "--remote-debugging-pipe",
             "about:blank"],
            preexec_fn=child_fds,
            pass_fds=(3, 4),
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=self._stderr,
        )
        os.close(to_child_r)
        os.close(from_child_w)
        self._write, self._read = to_child_w, from_child_r
        try:
            targets = self.call("Target.getTargets", session=False)["targetInfos"]
            page = next(t for t in targets if t["type"] == "page")
            self._session = self.call(
                "Target.attachToTarget", {"targetId": page["targetId"], "flatten": True},
                session=False,
            )["sessionId"]
            self.call("Emulation.setDeviceMetricsOverride", {
                "width": self.width, "height": self.height, "deviceScaleFactor": 1,
                "mobile": False,
            })
        except Exception:
            self.__exit__(None, None, None)
            raise
        return self

    def __exit__(self, *exc) -> None:
        if self.proc is not None and self.proc.poll() is None:
            try:
                self.call("Browser.close", session=False, timeout_s=5)
            except Exception:  # noqa: BLE001 - closing anyway
                pass
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        for fd in (getattr(self, "_write", None), getattr(self, "_read", None)):
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._stderr.close()
        shutil.rmtree(self._profile, ignore_errors=True)

    def log_tail(self, chars: int = 2000) -> str:
        try:
            with open(os.path.join(self._profile, "chromium.log"), errors="replace") as f:
                return f.read()[-chars:]
        except OSError:
            return ""

    # ------------------------------------------------------------------ protocol
    def call(self, method: str, params: dict | None = None, *, session: bool = True,
             timeout_s: float | None = None) -> dict:
        """Send one DevTools command and wait for its reply (events in between are dropped)."""
        self._next_id += 1
        message = {"id": self._next_id, "method": method, "params": params or {}}
        if session:
            message["sessionId"] = self._session
        os.write(self._write, json.dumps(message).encode() + b"\0")
        deadline = time.monotonic() + (timeout_s or self.timeout_s)
        while True:
            reply = self._receive(deadline, method)
            if reply.get("id") == self._next_id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply.get("result", {})

    def _receive(self, deadline: float, method: str) -> dict:
        while b"\0" not in self._buffer:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([self._read], [], [], left)[0]:
                raise TimeoutError(f"Chromium did not answer {method}: {self.log_tail()}")
            chunk = os.read(self._read, 1 << 20)
            if not chunk:
                raise RuntimeError(f"Chromium exited during {method}: {self.log_tail()}")
            self._buffer += chunk
        raw, self._buffer = self._buffer.split(b"\0", 1)
        return json.loads(raw)

    # ------------------------------------------------------------------ page
    def set_offline(self) -> None:
        """Cut the page off any network: what it shows must come from the file itself."""
        self.call("Network.enable")
        self.call("Network.emulateNetworkConditions", {
            "offline": True, "latency": 0, "downloadThroughput": 0, "uploadThroughput": 0,
        })

    def open(self, url: str) -> None:
        self.call("Page.enable")
        self.call("Page.navigate", {"url": url})

    def evaluate(self, expression: str):
        """Value of a JavaScript expression in the page (promises are awaited)."""
        result = self.call("Runtime.evaluate", {
            "expression": expression, "returnByValue": True, "awaitPromise": True,
        })
        if "exceptionDetails" in result:
            raise RuntimeError(f"JavaScript error in {expression!r}: {result['exceptionDetails']}")
        return result["result"].get("value")

    def wait_for(self, expression: str, *, timeout_s: float = 30.0, poll_s: float = 0.1):
        """Poll ``expression`` until it is truthy; returns its value."""
        deadline = time.monotonic() + timeout_s
        while True:
            value = self.evaluate(expression)
            if value:
                return value
            if time.monotonic() > deadline:
                raise TimeoutError(f"{expression!r} stayed false for {timeout_s} s")
            time.sleep(poll_s)

    def screenshot(self) -> np.ndarray:
        """The page as an (height, width, 3) uint8 RGB array."""
        from PIL import Image

        data = base64.b64decode(self.call("Page.captureScreenshot", {"format": "png"})["data"])
        return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))
