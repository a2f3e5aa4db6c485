"""A headless Chromium driven over the DevTools protocol, for the replay viewer's tests.

Chromium runs with ``--remote-debugging-pipe``: the protocol's JSON messages, each ended by a
NUL byte, go in on its file descriptor 3 and come out on 4. So no websocket client, no extra
package and no browser download are needed: only Debian's ``chromium`` (``make setup``).
"""

from __future__ import annotations

import base64
import fcntl
import io
import json
import os
import select
import shutil
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from PIL import Image

#: Names the browser goes by, in the order they are looked for on PATH.
EXECUTABLES = ("chromium", "chromium-browser", "google-chrome")


def find_chromium() -> str | None:
    """Path of a Chromium on PATH, or None."""
    for name in EXECUTABLES:
        path = shutil.which(name)
        if path is not None:
            return path
    return None


def _above_stdio(fd: int) -> int:
    """``fd`` moved to a descriptor ≥ 10 (the original is closed)."""
    moved = fcntl.fcntl(fd, fcntl.F_DUPFD_CLOEXEC, 10)
    os.close(fd)
    return moved


class BrowserError(RuntimeError):
    """The browser did not answer, or answered a command with an error."""


class Chromium:
    """One headless browser process with one page (tab).

    Args:
        executable: The browser's path.
        width: Viewport width, CSS pixels.
        height: Viewport height, CSS pixels.
        timeout: Seconds to wait for any answer.
    """

    def __init__(
        self, executable: str, width: int = 1280, height: int = 960, timeout: float = 60.0
    ) -> None:
        self.timeout = timeout
        self._profile = tempfile.TemporaryDirectory(prefix="midas-chromium-")
        self._log = open(Path(self._profile.name) / "stderr.log", "w+b")  # noqa: SIM115
        to_browser_r, self._to_browser = os.pipe()
        self._from_browser, from_browser_w = os.pipe()
        # The child's ends are moved above 4 first, so that placing them on 3 and 4 in the
        # child never overwrites one with the other.
        to_browser_r, from_browser_w = _above_stdio(to_browser_r), _above_stdio(from_browser_w)

        def child_fds() -> None:
            os.dup2(to_browser_r, 3)
            os.dup2(from_browser_w, 4)

        self._process = subprocess.Popen(
            [
                executable,
                "--headless",
                "--remote-debugging-pipe",
                "--no-sandbox",  # tests may run as root, where the sandbox refuses to start
                "--disable-gpu",
                "--no-first-run",
                "--no-default-browser-check",
                "--disable-extensions",
                f"--user-data-dir={self._profile.name}",
                f"--window-size={width},{height}",
                "about:blank",
            ],
            stdin=subprocess.DEVNULL,
            stdout=self._log,
            stderr=self._log,
            pass_fds=(3, 4),
            preexec_fn=child_fds,
        )
        os.close(to_browser_r)
        os.close(from_browser_w)
        self._buffer = b""
        self._next_id = 0
        #: Every event received, in order: (session id or None, method, params).
        self.events: list[tuple[str | None, str, dict[str, Any]]] = []
        target = self.call("Target.createTarget", {"url": "about:blank"})["targetId"]
        attached = self.call("Target.attachToTarget", {"targetId": target, "flatten": True})
        self.session: str = attached["sessionId"]
        for domain in ("Runtime", "Page", "Log", "Network"):
            self.call(f"{domain}.enable", session=self.session)
        self.call(
            "Emulation.setDeviceMetricsOverride",
            {"width": width, "height": height, "deviceScaleFactor": 1, "mobile": False},
            session=self.session,
        )

    # ------------------------------------------------------------------ protocol
    def _read_message(self, deadline: float) -> dict[str, Any]:
        while b"\0" not in self._buffer:
            left = deadline - time.monotonic()
            ready, _, _ = select.select([self._from_browser], [], [], max(0.0, left))
            if not ready:
                raise BrowserError(f"no answer from the browser within {self.timeout} s")
            chunk = os.read(self._from_browser, 1 << 20)
            if not chunk:
                raise BrowserError(f"the browser exited: {self.stderr()[-2000:]}")
            self._buffer += chunk
        raw, self._buffer = self._buffer.split(b"\0", 1)
        message: dict[str, Any] = json.loads(raw)
        return message

    def call(
        self, method: str, params: dict[str, Any] | None = None, session: str | None = None
    ) -> dict[str, Any]:
        """Send one command and return its result (events that arrive meanwhile are kept)."""
        self._next_id += 1
        command: dict[str, Any] = {"id": self._next_id, "method": method, "params": params or {}}
        if session is not None:
            command["sessionId"] = session
        os.write(self._to_browser, json.dumps(command).encode() + b"\0")
        deadline = time.monotonic() + self.timeout
        while True:
            message = self._read_message(deadline)
            if message.get("id") == self._next_id:
                if "error" in message:
                    raise BrowserError(f"{method}: {message['error']}")
                result: dict[str, Any] = message.get("result", {})
                return result
            if "method" in message:
                self.events.append(
                    (message.get("sessionId"), message["method"], message.get("params", {}))
                )

    def wait_for_event(self, method: str, since: int = 0) -> dict[str, Any]:
        """Parameters of the first event ``method`` of the page at or after ``events[since]``."""
        deadline = time.monotonic() + self.timeout
        while True:
            for session, name, params in self.events[since:]:
                if name == method and session == self.session:
                    return params
            since = len(self.events)
            message = self._read_message(deadline)
            if "method" in message:
                self.events.append(
                    (message.get("sessionId"), message["method"], message.get("params", {}))
                )

    # ------------------------------------------------------------------ the page
    def open(self, url: str) -> None:
        """Navigate the page to ``url`` and wait for its load event."""
        mark = len(self.events)
        self.call("Page.navigate", {"url": url}, session=self.session)
        self.wait_for_event("Page.loadEventFired", since=mark)

    def evaluate(self, expression: str) -> Any:
        """The value of a JavaScript expression in the page (awaited if it is a promise)."""
        result = self.call(
            "Runtime.evaluate",
            {"expression": expression, "returnByValue": True, "awaitPromise": True},
            session=self.session,
        )
        if "exceptionDetails" in result:
            raise BrowserError(f"{expression!r} threw: {result['exceptionDetails']}")
        return result["result"].get("value")

    def click(self, selector: str) -> None:
        """A real left click (mouse pressed and released) at the centre of the element."""
        box = self.evaluate(
            f"(() => {{ const r = document.querySelector({json.dumps(selector)})"
            ".getBoundingClientRect(); return [r.left + r.width / 2, r.top + r.height / 2]; })()"
        )
        self.click_at(float(box[0]), float(box[1]))

    def click_at(self, x: float, y: float) -> None:
        """A real left click at viewport position (x, y), CSS pixels."""
        for kind in ("mousePressed", "mouseReleased"):
            self.call(
                "Input.dispatchMouseEvent",
                {"type": kind, "x": x, "y": y, "button": "left", "buttons": 1, "clickCount": 1},
                session=self.session,
            )

    def press(self, key: str, code: str, key_code: int) -> None:
        """A key pressed and released (e.g. ``"ArrowRight", "ArrowRight", 39``)."""
        for kind in ("keyDown", "keyUp"):
            self.call(
                "Input.dispatchKeyEvent",
                {"type": kind, "key": key, "code": code, "windowsVirtualKeyCode": key_code},
                session=self.session,
            )

    def screenshot(self) -> NDArray[np.uint8]:
        """The viewport as an (H, W, 3) uint8 RGB image."""
        data = self.call("Page.captureScreenshot", {"format": "png"}, session=self.session)
        with Image.open(io.BytesIO(base64.b64decode(data["data"]))) as image:
            return np.asarray(image.convert("RGB"))

    def errors(self) -> list[str]:
        """What the page reported as wrong: uncaught exceptions, ``console.error`` and
        ``console.assert`` calls, and error entries of the browser's log (failed loads)."""
        found = []
        for session, method, params in self.events:
            if session != self.session:
                continue
            if method == "Runtime.exceptionThrown":
                details = params["exceptionDetails"]
                found.append(str(details.get("exception", {}).get("description", details)))
            elif method == "Runtime.consoleAPICalled" and params["type"] in ("error", "assert"):
                found.append(" ".join(str(a.get("value", a)) for a in params["args"]))
            elif method == "Log.entryAdded" and params["entry"]["level"] == "error":
                found.append(params["entry"]["text"])
        return found

    def requests(self) -> list[str]:
        """URLs of every request the page made."""
        return [
            params["request"]["url"]
            for session, method, params in self.events
            if session == self.session and method == "Network.requestWillBeSent"
        ]

    def stderr(self) -> str:
        """What the browser process wrote on stdout and stderr so far."""
        self._log.flush()
        self._log.seek(0)
        return self._log.read().decode(errors="replace")

    def close(self) -> None:
        """End the browser (politely, then by force) and remove its profile."""
        try:
            os.write(self._to_browser, json.dumps({"id": 0, "method": "Browser.close"}).encode())
            os.write(self._to_browser, b"\0")
        except OSError:
            pass
        try:
            self._process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self._process.kill()
            self._process.wait(timeout=10)
        for fd in (self._to_browser, self._from_browser):
            os.close(fd)
        self._log.close()
        self._profile.cleanup()
