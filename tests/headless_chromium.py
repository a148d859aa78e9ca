"""A page rendered in a real headless Chromium, inspected as a reader's browser sees it: the
Chrome DevTools Protocol over `--remote-debugging-pipe` (JSON messages separated by NUL bytes on
file descriptors 3 and 4), so no driver library or websocket client is needed.

`render(path)` opens a local HTML file, waits for its load event and returns what the page
showed: its images (loaded, natural size, the share of non-white pixels once drawn), its
`<figure>` elements' data attributes, and every console error, uncaught exception and failed
load the browser logged.
"""

from __future__ import annotations

import fcntl
import json
import os
import select
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

CANDIDATES = ("chromium", "chromium-browser", "google-chrome")
"""Executables tried, in order (Debian's package installs /usr/bin/chromium)."""

INSPECT = """(() => {
  const ink = (img) => {
    const c = document.createElement('canvas');
    c.width = img.naturalWidth; c.height = img.naturalHeight;
    if (!c.width || !c.height) return 0;
    const g = c.getContext('2d');
    g.drawImage(img, 0, 0);
    const px = g.getImageData(0, 0, c.width, c.height).data;
    let dark = 0;
    for (let i = 0; i < px.length; i += 4) if (px[i] + px[i + 1] + px[i + 2] < 600) dark++;
    return dark / (c.width * c.height);
  };
  return {
    title: document.title,
    images: Array.from(document.images).map(img => ({alt: img.alt, complete: img.complete,
      width: img.naturalWidth, height: img.naturalHeight, ink: ink(img)})),
    figures: Array.from(document.querySelectorAll('figure')).map(f => ({
      number: f.dataset.figure, points: Number(f.dataset.points),
      nonempty: f.dataset.nonempty === 'true', images: f.querySelectorAll('img').length,
      caption: (f.querySelector('figcaption') || {}).textContent || ''})),
    verdicts: Array.from(document.querySelectorAll('td.reproduced, td.not-reproduced, '
      + 'td.undetermined')).map(td => td.textContent),
  };
})()"""
"""What the page holds, evaluated in it once loaded."""


def executable() -> str | None:
    """The Chromium to run, None when none is installed."""
    return next((found for name in CANDIDATES if (found := shutil.which(name))), None)


@dataclass
class Rendered:
    """What a page showed: INSPECT's answer, and the errors the browser reported."""

    page: dict[str, Any]
    errors: list[str] = field(default_factory=list)


class _Pipe:
    """A CDP session with a Chromium started on a pipe."""

    def __init__(self, binary: str, profile: str) -> None:
        to_browser, self._write = os.pipe()
        self._read, from_browser = os.pipe()
        high = [fcntl.fcntl(fd, fcntl.F_DUPFD_CLOEXEC, 10) for fd in (to_browser, from_browser)]

        def attach() -> None:  # in the child: fd 3 reads commands, fd 4 writes answers
            os.dup2(high[0], 3)
            os.dup2(high[1], 4)

        self.process = subprocess.Popen(
            [binary, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
             "--remote-debugging-pipe", f"--user-data-dir={profile}", "about:blank"],
            preexec_fn=attach, close_fds=False, stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        for fd in (to_browser, from_browser, *high):
            os.close(fd)
        self._buffer = b""
        self._id = 0
        self.events: list[dict[str, Any]] = []

    def send(self, method: str, params: dict | None = None, session: str | None = None,
             timeout: float = 30.0) -> dict[str, Any]:
        self._id += 1
        message = {"id": self._id, "method": method, "params": params or {}}
        if session:
            message["sessionId"] = session
        os.write(self._write, json.dumps(message).encode() + b"\0")
        answer = self.wait(lambda m, i=self._id: m.get("id") == i, timeout)
        if "error" in answer:
            raise RuntimeError(f"{method}: {answer['error']}")
        return answer["result"]

    def wait(self, wanted, timeout: float = 30.0) -> dict[str, Any]:
        """The next message `wanted` accepts; the others are kept as events."""
        end = time.monotonic() + timeout
        while True:
            while b"\0" in self._buffer:
                raw, self._buffer = self._buffer.split(b"\0", 1)
                message = json.loads(raw)
                if wanted(message):
                    return message
                self.events.append(message)
            left = end - time.monotonic()
            if left <= 0:
                raise TimeoutError("Chromium did not answer in time")
            if select.select([self._read], [], [], left)[0]:
                chunk = os.read(self._read, 1 << 20)
                if not chunk:
                    raise RuntimeError("Chromium closed its debugging pipe")
                self._buffer += chunk

    def close(self) -> None:
        try:
            self.send("Browser.close", timeout=5.0)
        except (OSError, RuntimeError, TimeoutError):
            pass
        try:
            self.process.wait(10)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
        os.close(self._write)
        os.close(self._read)


def _errors(events: list[dict[str, Any]]) -> list[str]:
    """Console errors, uncaught exceptions and failed loads among CDP events."""
    out = []
    for event in events:
        method, params = event.get("method"), event.get("params", {})
        if method == "Runtime.consoleAPICalled" and params.get("type") in ("error", "assert"):
            out.append("console: " + " ".join(str(a.get("value", a.get("description", "")))
                                              for a in params.get("args", [])))
        elif method == "Runtime.exceptionThrown":
            out.append("exception: " + params["exceptionDetails"].get("text", ""))
        elif method == "Log.entryAdded" and params["entry"].get("level") == "error":
            out.append(f"log: {params['entry'].get('text')} {params['entry'].get('url', '')}")
    return out


def render(path: Path, binary: str | None = None, timeout: float = 60.0) -> Rendered:
    """Open `path` (a local HTML file) in headless Chromium and report what it showed."""
    binary = binary or executable()
    if binary is None:
        raise FileNotFoundError("no Chromium installed")
    with tempfile.TemporaryDirectory() as profile:
        pipe = _Pipe(binary, profile)
        try:
            target = pipe.send("Target.createTarget", {"url": "about:blank"})["targetId"]
            session = pipe.send("Target.attachToTarget",
                                {"targetId": target, "flatten": True})["sessionId"]
            for domain in ("Page", "Runtime", "Log"):
                pipe.send(f"{domain}.enable", session=session)
            pipe.send("Page.navigate", {"url": path.resolve().as_uri()}, session=session)
            pipe.wait(lambda m: m.get("method") == "Page.loadEventFired", timeout)
            answer = pipe.send("Runtime.evaluate", {"expression": INSPECT,
                                                    "returnByValue": True}, session=session)
            if "exceptionDetails" in answer:
                raise RuntimeError(f"inspecting the page failed: {answer['exceptionDetails']}")
            return Rendered(answer["result"]["value"], _errors(pipe.events))
        finally:
            pipe.close()
