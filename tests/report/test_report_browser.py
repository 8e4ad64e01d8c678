"""End-to-end: `veil report` on two small images, opened from a file:// URL in headless
Chromium.

Chromium is driven through the DevTools protocol over ``--remote-debugging-pipe`` (file
descriptors 3 and 4, NUL-separated JSON): no port, no websocket library, no Selenium — only
the Debian ``chromium`` package, which ``make test`` installs when it is missing.

The test asserts what a reader would notice: every ``<img>`` decoded (naturalWidth > 0),
every table has body rows, and the page logged no console error, script exception or
failed resource load. It saves a screenshot next to the report; with
``VEIL_UPDATE_SCREENSHOT=1`` (or when it is missing) also to ``docs/img/report.png``, the
README's screenshot.
"""

from __future__ import annotations

import base64
import fcntl
import json
import os
import select
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
SCREENSHOT = ROOT / "docs" / "img" / "report.png"
TIMEOUT_S = 60.0
FLAGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
    "--disable-component-update", "--no-first-run", "--disable-sync",
    "--disable-default-apps", "--disable-extensions", "--mute-audio", "--hide-scrollbars",
    "--remote-debugging-pipe",
]


def _chromium() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        path = shutil.which(name)
        if path:
            return path
    return None


class Browser:
    """A minimal DevTools-protocol client over Chromium's debugging pipe."""

    def __init__(self, exe: str, profile: Path):
        cmd_r, self._w = os.pipe()      # we write commands, Chromium reads fd 3
        self._r, res_w = os.pipe()      # Chromium writes fd 4, we read
        # park the child's ends above 10 so dup2 onto 3 / 4 cannot clobber them
        hi_r = fcntl.fcntl(cmd_r, fcntl.F_DUPFD, 10)
        hi_w = fcntl.fcntl(res_w, fcntl.F_DUPFD, 10)

        def child() -> None:
            os.dup2(hi_r, 3)
            os.dup2(hi_w, 4)

        self.log = profile / "chromium.log"
        with open(self.log, "wb") as err:
            self.proc = subprocess.Popen(
                [exe, *FLAGS, f"--user-data-dir={profile}", "about:blank"],
                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=err,
                pass_fds=(3, 4), preexec_fn=child)
        for fd in (cmd_r, res_w, hi_r, hi_w):
            os.close(fd)
        self._buf = b""
        self._id = 0
        self.events: list[dict[str, Any]] = []
        self.deadline = time.monotonic() + TIMEOUT_S

    def _next(self, until: float) -> dict[str, Any] | None:
        while b"\0" not in self._buf:
            left = min(until, self.deadline) - time.monotonic()
            if left <= 0:
                return None
            ready, _, _ = select.select([self._r], [], [], left)
            if ready:
                chunk = os.read(self._r, 1 << 20)
                if not chunk:
                    raise RuntimeError("Chromium closed the pipe; its log:\n"
                                       + self.log.read_text(errors="replace")[-3000:])
                self._buf += chunk
        raw, self._buf = self._buf.split(b"\0", 1)
        return json.loads(raw)

    def wait(self, pred: Any, what: str, seconds: float = TIMEOUT_S) -> dict[str, Any]:
        until = time.monotonic() + seconds
        while True:
            msg = self._next(until)
            if msg is None:
                raise TimeoutError(f"no {what} from Chromium in time")
            if pred(msg):
                return msg
            self.events.append(msg)

    def drain(self, seconds: float) -> None:
        until = time.monotonic() + seconds
        while (msg := self._next(until)) is not None:
            self.events.append(msg)

    def send(self, method: str, params: dict | None = None, session: str | None = None
             ) -> dict[str, Any]:
        self._id += 1
        msg: dict[str, Any] = {"id": self._id, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        os.write(self._w, json.dumps(msg).encode() + b"\0")
        n = self._id
        reply = self.wait(lambda m: m.get("id") == n, f"reply to {method}")
        if "error" in reply:
            raise RuntimeError(f"{method}: {reply['error']}")
        return reply.get("result", {})

    def close(self) -> None:
        try:
            self.send("Browser.close")
            self.proc.wait(timeout=10)
        except Exception:
            pass
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
                self.proc.wait(timeout=10)
            os.close(self._w)
            os.close(self._r)


_PROBE = """JSON.stringify({
  images: [...document.images].map(i => ({src: i.getAttribute('src'), complete: i.complete,
                                          w: i.naturalWidth, h: i.naturalHeight})),
  tables: [...document.querySelectorAll('table')].map(t => ({
      caption: t.caption ? t.caption.textContent : '',
      rows: t.tBodies.length ? t.tBodies[0].rows.length : 0})),
  sections: [...document.querySelectorAll('main > section')].map(s => s.id),
  unavailable: [...document.querySelectorAll('.unavailable, .failed')].map(
      e => e.textContent),
  height: document.documentElement.scrollHeight,
  scripts: document.scripts.length
})"""


def _errors(events: list[dict[str, Any]]) -> list[str]:
    out = []
    for e in events:
        method, p = e.get("method"), e.get("params", {})
        if method == "Runtime.exceptionThrown":
            out.append(f"exception: {p['exceptionDetails'].get('text')}")
        elif method == "Runtime.consoleAPICalled" and p.get("type") in ("error", "assert"):
            out.append(f"console.{p['type']}: {p.get('args')}")
        elif method == "Log.entryAdded" and p["entry"].get("level") == "error":
            out.append(f"log: {p['entry'].get('text')} {p['entry'].get('url', '')}")
    return out


def _make_images(folder: Path) -> list[Path]:
    """Two small photographs from scikit-image, written as ordinary PNG files."""
    from skimage import data
    from skimage.transform import resize

    from veil.io import write_image

    out = []
    for name in ("chelsea", "coffee"):
        img = getattr(data, name)()
        small = resize(img, (64, 96), anti_aliasing=True)
        out.append(write_image(folder / f"{name}.png", (small * 255).round().astype(np.uint8)))
    return out


def test_report_in_headless_chromium(tmp_path: Path) -> None:
    exe = _chromium()
    if exe is None:
        if os.environ.get("CI"):
            pytest.fail("Chromium is missing in CI: `make test` should have installed the "
                        "Debian package chromium")
        pytest.skip("Chromium is not installed (make test installs it: apt-get install "
                    "chromium)")
    imgs = _make_images(tmp_path)
    out = tmp_path / "report"
    run = subprocess.run(
        [sys.executable, "-m", "veil", "report", *map(str, imgs), "--out", str(out),
         "--quick"],
        capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    index = out / "index.html"
    assert index.is_file()
    assert "index.html" in run.stdout

    profile = tmp_path / "profile"
    profile.mkdir()
    browser = Browser(exe, profile)
    try:
        targets = browser.send("Target.getTargets")["targetInfos"]
        page = next(t for t in targets if t["type"] == "page")
        session = browser.send("Target.attachToTarget",
                               {"targetId": page["targetId"], "flatten": True})["sessionId"]
        for domain in ("Page", "Runtime", "Log"):
            browser.send(f"{domain}.enable", session=session)
        browser.send("Emulation.setDeviceMetricsOverride",
                     {"width": 1280, "height": 900, "deviceScaleFactor": 1,
                      "mobile": False}, session=session)
        nav = browser.send("Page.navigate", {"url": index.as_uri()}, session=session)
        assert "errorText" not in nav, nav
        browser.wait(lambda m: m.get("method") == "Page.loadEventFired", "load event")
        browser.drain(0.3)  # late console messages
        probe = browser.send("Runtime.evaluate",
                             {"expression": _PROBE, "returnByValue": True},
                             session=session)
        info = json.loads(probe["result"]["value"])
        # the top of the page (highlights, images, first figures) for the README
        clip = {"x": 0, "y": 0, "width": 1280, "height": min(int(info["height"]), 1800),
                "scale": 1}
        shot = browser.send("Page.captureScreenshot",
                            {"format": "png", "captureBeyondViewport": True, "clip": clip},
                            session=session)["data"]
        browser.drain(0.2)
    finally:
        browser.close()

    png = base64.b64decode(shot)
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    (out / "screenshot.png").write_bytes(png)
    if os.environ.get("VEIL_UPDATE_SCREENSHOT") == "1" or not SCREENSHOT.exists():
        SCREENSHOT.parent.mkdir(parents=True, exist_ok=True)
        SCREENSHOT.write_bytes(png)

    assert info["scripts"] == 0, "the report must not need JavaScript"
    assert info["images"], "the report shows no image"
    broken = [i["src"] for i in info["images"] if not (i["complete"] and i["w"] > 0)]
    assert not broken, f"images that did not load: {broken}"
    assert info["tables"], "the report has no table"
    empty = [t["caption"] for t in info["tables"] if t["rows"] == 0]
    assert not empty, f"tables without rows: {empty}"
    summary = json.loads((out / "report.json").read_text(encoding="utf-8"))
    keys = [s["key"] for s in summary["sections"]]
    assert set(info["sections"]) >= set(keys), (info["sections"], keys)
    # a section may be unavailable while its module is missing, but none may crash
    failed = [(s["key"], s["reason"]) for s in summary["sections"] if s["status"] == "failed"]
    assert not failed, failed
    errors = _errors(browser.events)
    assert not errors, errors
    # every relative link in the page points at a file that exists (offline readable)
    import re

    html_text = index.read_text(encoding="utf-8")
    assert "http://" not in html_text and "https://" not in html_text
    for ref in re.findall(r'(?:src|href)="(?!data:)([^"#][^"]*)"', html_text):
        assert (out / ref).is_file(), f"dangling link {ref}"
