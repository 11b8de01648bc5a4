"""A real headless Chromium driven over the DevTools protocol: load a page, collect console errors and failed
loads, check every image decoded, take a screenshot."""

from __future__ import annotations

import base64
import json
import shutil
import subprocess
import tempfile
import time
import urllib.request
from dataclasses import dataclass, field
from pathlib import Path

import websocket

FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-background-networking",
         "--disable-component-update", "--disable-sync"]
INSTALL_HINT = "install Debian's chromium (`make test` runs scripts/system-deps.sh, which does) or put it on PATH"


@dataclass
class PageResult:
    errors: list[str] = field(default_factory=list)  # console errors, uncaught exceptions, failed loads
    images: int = 0
    broken: list[str] = field(default_factory=list)  # images that did not decode
    screenshot: bytes = b""
    scroll_width: int = 0  # the document's width in CSS px: above the window's, the page scrolls sideways
    height: int = 0  # the document's height in CSS px
    tops: dict[str, float] = field(default_factory=dict)  # element id -> its top in the document (CSS px)


def chromium() -> str:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        if path := shutil.which(name):
            return path
    raise FileNotFoundError(f"no Chromium found: {INSTALL_HINT}")


class Browser:
    def __init__(self, width: int = 1400, height: int = 2400, timeout_s: float = 60.0) -> None:
        self.profile = tempfile.mkdtemp(prefix="ablate-chromium-")
        self.proc = subprocess.Popen([chromium(), *FLAGS, f"--user-data-dir={self.profile}", "--remote-debugging-port=0",
                                      f"--window-size={width},{height}", "about:blank"],
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        self.timeout_s, self._id = timeout_s, 0
        port_file = Path(self.profile) / "DevToolsActivePort"
        deadline = time.monotonic() + timeout_s
        while not (port_file.exists() and port_file.read_text().strip()):
            if self.proc.poll() is not None or time.monotonic() > deadline:
                self.close()
                raise RuntimeError(f"Chromium did not start (exit {self.proc.returncode})")
            time.sleep(0.1)
        port = int(port_file.read_text().split()[0])
        targets = json.loads(urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=10).read())
        page = next(t for t in targets if t["type"] == "page")
        self.ws = websocket.create_connection(page["webSocketDebuggerUrl"], timeout=timeout_s, suppress_origin=True)
        self.events: list[dict] = []

    def call(self, method: str, **params) -> dict:
        self._id += 1
        self.ws.send(json.dumps({"id": self._id, "method": method, "params": params}))
        while True:
            msg = json.loads(self.ws.recv())
            if msg.get("id") == self._id:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg.get("result", {})
            self.events.append(msg)

    def wait_for(self, event: str) -> None:
        deadline = time.monotonic() + self.timeout_s
        while not any(e.get("method") == event for e in self.events):
            if time.monotonic() > deadline:
                raise TimeoutError(f"no {event} within {self.timeout_s} s")
            self.events.append(json.loads(self.ws.recv()))

    def open(self, url: str, ids: tuple[str, ...] = ()) -> PageResult:
        for domain in ("Page", "Runtime", "Log", "Network"):
            self.call(f"{domain}.enable")
        self.call("Page.navigate", url=url)
        self.wait_for("Page.loadEventFired")
        imgs = self.call("Runtime.evaluate", returnByValue=True, expression=(
            "Array.from(document.images).map(i => [i.alt, i.complete && i.naturalWidth > 0])"))["result"]["value"]
        shot = self.call("Page.captureScreenshot", format="png", captureBeyondViewport=False)
        width, height, tops = self.call("Runtime.evaluate", returnByValue=True, expression=(
            "[document.documentElement.scrollWidth, document.documentElement.scrollHeight, "
            f"{json.dumps(list(ids))}.map(i => {{ const e = document.getElementById(i); "
            "return e ? e.getBoundingClientRect().top + window.scrollY : null; })]"))["result"]["value"]
        res = PageResult(images=len(imgs), broken=[alt for alt, ok in imgs if not ok],
                         screenshot=base64.b64decode(shot["data"]), scroll_width=width, height=height,
                         tops={i: t for i, t in zip(ids, tops) if t is not None})
        for e in self.events:
            m, p = e.get("method"), e.get("params", {})
            if m == "Runtime.consoleAPICalled" and p.get("type") in ("error", "assert"):
                res.errors.append("console: " + " ".join(str(a.get("value", a.get("description"))) for a in p["args"]))
            elif m == "Runtime.exceptionThrown":
                res.errors.append("exception: " + p["exceptionDetails"].get("text", ""))
            elif m == "Log.entryAdded" and p["entry"]["level"] == "error":
                res.errors.append(f"log: {p['entry'].get('text')} {p['entry'].get('url', '')}")
            elif m == "Network.loadingFailed":
                res.errors.append(f"load failed: {p.get('errorText')}")
        return res

    def close(self) -> None:
        if hasattr(self, "ws"):
            self.ws.close()
        self.proc.terminate()
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
        shutil.rmtree(self.profile, ignore_errors=True)

    def __enter__(self) -> Browser:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
