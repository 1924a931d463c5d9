"""The viewer page in a real browser: Debian's Chromium, headless, driven over the DevTools
protocol on a pipe (``--remote-debugging-pipe``: no websocket library, no open port).

The page must load without console errors or exceptions, scrub to the last knot (the robot trace
then holds the last frame's vertices), and render a screenshot that is not blank. Skips, saying
why, where Chromium is not installed (``.ci/run`` installs it from Debian's packages).
"""

from __future__ import annotations

import base64
import fcntl
import io
import json
import os
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

CHROMIUM = Path("/usr/bin/chromium")
TIMEOUT_S = 20.0

pytestmark = pytest.mark.skipif(not (CHROMIUM.is_file() and os.access(CHROMIUM, os.X_OK)),
                                reason="Chromium not installed at /usr/bin/chromium (Debian: apt-get install -y chromium)")


class DevTools:
    """A headless Chromium and one page target, spoken to in CDP messages (NUL-terminated JSON on
    file descriptors 3 (to the browser) and 4 (from it))."""

    def __init__(self, user_data_dir: Path):
        to_chrome_r, self._to_chrome = os.pipe()
        self._from_chrome, from_chrome_w = os.pipe()

        def fds() -> None:  # runs in the child: the pipe ends at the descriptors Chromium expects
            a, b = fcntl.fcntl(to_chrome_r, fcntl.F_DUPFD, 10), fcntl.fcntl(from_chrome_w, fcntl.F_DUPFD, 10)
            os.dup2(a, 3)
            os.dup2(b, 4)

        self.proc = subprocess.Popen(
            [str(CHROMIUM), "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
             "--no-first-run", "--disable-component-update", "--disable-sync", "--disable-extensions",
             "--disable-dev-shm-usage", "--enable-unsafe-swiftshader", "--remote-debugging-pipe", f"--user-data-dir={user_data_dir}",
             "--window-size=1200,800", "about:blank"],
            preexec_fn=fds, pass_fds=(3, 4), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        )
        os.close(to_chrome_r)
        os.close(from_chrome_w)
        self._buf = b""
        self._id = 0
        self.events: list[dict] = []
        self.session = ""

    def _read_message(self, deadline: float) -> dict:
        import select

        while b"\0" not in self._buf:
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError("no answer from Chromium")
            ready, _, _ = select.select([self._from_chrome], [], [], left)
            if ready:
                chunk = os.read(self._from_chrome, 1 << 20)
                if not chunk:
                    raise RuntimeError("Chromium closed the DevTools pipe")
                self._buf += chunk
        msg, self._buf = self._buf.split(b"\0", 1)
        return json.loads(msg)

    def call(self, method: str, params: dict | None = None, session: bool = True, timeout: float = TIMEOUT_S) -> dict:
        self._id += 1
        msg = {"id": self._id, "method": method, "params": params or {}}
        if session and self.session:
            msg["sessionId"] = self.session
        os.write(self._to_chrome, json.dumps(msg).encode() + b"\0")
        deadline = time.monotonic() + timeout
        while True:
            reply = self._read_message(deadline)
            if reply.get("id") == self._id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply.get("result", {})
            self.events.append(reply)

    def wait_event(self, method: str, timeout: float = TIMEOUT_S) -> dict:
        for i, e in enumerate(self.events):
            if e.get("method") == method:
                return self.events.pop(i)
        deadline = time.monotonic() + timeout
        while True:
            e = self._read_message(deadline)
            if e.get("method") == method:
                return e
            self.events.append(e)

    def open_page(self) -> None:
        target = self.call("Target.createTarget", {"url": "about:blank"}, session=False)["targetId"]
        self.session = self.call("Target.attachToTarget", {"targetId": target, "flatten": True}, session=False)["sessionId"]
        for domain in ("Page", "Runtime", "Log"):
            self.call(f"{domain}.enable")

    def evaluate(self, expression: str, timeout: float = TIMEOUT_S):
        r = self.call("Runtime.evaluate", {"expression": expression, "awaitPromise": True, "returnByValue": True}, timeout=timeout)
        if "exceptionDetails" in r:
            raise AssertionError(f"page script failed: {r['exceptionDetails'].get('exception', {}).get('description', r['exceptionDetails'])}")
        return r["result"].get("value")

    def errors(self) -> list[str]:
        """Console errors, uncaught exceptions and error log entries seen so far."""
        out = []
        for e in self.events:
            m, p = e.get("method"), e.get("params", {})
            if m == "Runtime.exceptionThrown":
                out.append(p["exceptionDetails"].get("exception", {}).get("description") or p["exceptionDetails"].get("text", ""))
            elif m == "Runtime.consoleAPICalled" and p.get("type") in ("error", "assert"):
                out.append(" ".join(str(a.get("value", a.get("description", ""))) for a in p.get("args", [])))
            elif m == "Log.entryAdded" and p.get("entry", {}).get("level") == "error":
                out.append(p["entry"].get("text", ""))
        return out

    def close(self) -> None:
        try:
            self.call("Browser.close", session=False, timeout=5)
        except Exception:  # noqa: BLE001 - closing a browser that is already gone
            pass
        try:
            self.proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        os.close(self._to_chrome)
        os.close(self._from_chrome)


@pytest.fixture
def browser(tmp_path):
    dt = DevTools(tmp_path / "chromium-profile")
    try:
        dt.open_page()
        yield dt
    finally:
        dt.close()
        shutil.rmtree(tmp_path / "chromium-profile", ignore_errors=True)


@pytest.fixture(scope="module")
def page(tmp_path_factory):
    from kpamctl.viz import write_page
    from tests.test_viz import planned_trajectory

    path = tmp_path_factory.mktemp("viz-browser") / "plan.html"
    info = write_page(planned_trajectory(), path)
    return path, info


SCRUB_TO_LAST = """
(async () => {
  const values = v => {  // plotly's base64 typed arrays ({dtype: 'f4', bdata}) or plain arrays
    if (v && v.bdata) {
      const s = atob(v.bdata), u = new Uint8Array(s.length);
      for (let i = 0; i < s.length; i++) u[i] = s.charCodeAt(i);
      return Array.from(new Float32Array(u.buffer));
    }
    return Array.from(v);
  };
  const gd = document.getElementById('plan');
  const frames = gd._transitionData._frames, last = frames.length - 1;
  await Plotly.animate(gd, [String(last)], {mode: 'immediate', frame: {duration: 0, redraw: true}, transition: {duration: 0}});
  const robot = gd.data.findIndex(t => t.name === 'robot');
  const slot = frames[last].traces.indexOf(robot);
  const want = values(frames[last].data[slot].z), first = values(frames[0].data[slot].z);
  const got = values(gd._fullData[robot].z);
  const gap = (a, b) => a.length === b.length ? Math.max(...a.map((v, i) => Math.abs(v - b[i]))) : Infinity;
  return {last, n: got.length, shown_vs_last: gap(got, want), first_vs_last: gap(first, want),
          slider: gd._fullLayout.sliders[0].active};
})()
"""


def test_page_renders_without_errors_scrubs_to_the_last_knot_and_draws_pixels(browser, page):
    path, info = page
    browser.call("Page.navigate", {"url": path.resolve().as_uri()})
    browser.wait_event("Page.loadEventFired")
    ready = browser.evaluate("new Promise(r => { const t0 = Date.now(); (function poll() {"
                             " const gd = document.getElementById('plan');"
                             " if (gd && gd._fullLayout && gd._transitionData && gd._transitionData._frames.length) r(true);"
                             " else if (Date.now() - t0 > 10000) r(false); else setTimeout(poll, 50); })(); })")
    assert ready, "the plot did not appear"
    assert browser.evaluate("typeof Plotly") == "object"
    assert browser.evaluate("document.querySelectorAll('script[src]').length") == 0  # nothing fetched

    result = browser.evaluate(SCRUB_TO_LAST)
    assert result["last"] == info.knots - 1 and result["n"] > 0, result
    assert result["shown_vs_last"] < 1e-6, result  # the robot is drawn at the last knot …
    assert result["first_vs_last"] > 0.01, result  # … which is not where it started
    assert result["slider"] == info.knots - 1, result  # and the slider followed

    browser.evaluate("new Promise(r => requestAnimationFrame(() => requestAnimationFrame(() => r(true))))")
    shot = browser.call("Page.captureScreenshot", {"format": "png"})["data"]
    from PIL import Image

    img = np.asarray(Image.open(io.BytesIO(base64.b64decode(shot))).convert("RGB"), dtype=float)
    assert img.shape[0] > 200 and img.shape[1] > 200
    # not blank: many distinct colours, and well-spread pixel values (white page + axes alone is not enough)
    colours = len(np.unique((img // 8).reshape(-1, 3), axis=0))
    assert colours > 200, colours
    assert img.std() > 20, img.std()
    errors = browser.errors()
    assert not errors, errors
