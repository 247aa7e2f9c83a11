#!/usr/bin/env python
"""Open every page of the built crm book in headless Chromium and fail on what a reader would see.

    python scripts/check_book.py                       # the site of book/_build
    python scripts/check_book.py --build DIR --full    # another build; full-page screenshots

Reads the page list from ``<build>/crm-book.json`` (written by ``scripts/build_book.py``) and,
for each page, through the DevTools protocol (over ``--remote-debugging-pipe``, standard library
only), fails on:

* a page of the table of contents that was not built, or a local link to a missing file;
* a console error, an uncaught exception, or a resource that failed to load;
* any request that leaves the machine (the site must work offline): the browser's name
  resolution is switched off, so such a request also fails;
* a broken image (not loaded, or zero size);
* math that MathJax did not typeset, or typeset as an error;
* a page wider than the window (``--width 390``: a phone), with the elements that stick out.

Screenshots go to ``<build>/screenshots/<page>.png`` and a summary to
``<build>/screenshots/report.json``. Exits 2 when no Chromium is installed.
"""

from __future__ import annotations

import argparse
import base64
import json
import os
import select
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from urllib.parse import unquote, urlparse

ROOT = Path(__file__).resolve().parents[1]
CANDIDATES = ("/usr/lib/chromium/chromium", "chromium", "chromium-browser", "google-chrome",
              "google-chrome-stable")
FLAGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
    "--disable-component-update", "--disable-sync", "--no-first-run",
    "--no-default-browser-check", "--disable-extensions", "--mute-audio", "--hide-scrollbars",
    "--disable-dev-shm-usage", "--allow-file-access-from-files",
    # nothing may come from the network: every host name fails to resolve
    "--host-resolver-rules=MAP * ~NOTFOUND",
    "--remote-debugging-pipe",
]
LOCAL_SCHEMES = ("file", "data", "blob", "about", "chrome", "devtools", "chrome-extension")

# runs in the page once it has loaded: waits for MathJax and the images, then reports
PAGE_CHECK = r"""
(async () => {
  document.querySelectorAll('img[loading="lazy"]').forEach(i => { i.loading = 'eager'; });
  if (window.MathJax && MathJax.startup && MathJax.startup.promise) {
    try { await MathJax.startup.promise; } catch (e) {}
  }
  await Promise.all([...document.images].map(i => i.decode().catch(() => null)));
  await new Promise(r => setTimeout(r, 150));
  const main = document.querySelector('main') || document.body;
  const links = [...document.querySelectorAll('a[href]')].map(a => a.href);
  return {
    title: document.title,
    h1: (document.querySelector('h1') || {}).textContent || null,
    text_length: (main.innerText || '').length,
    images: document.images.length,
    broken_images: [...document.images]
      .filter(i => !i.complete || i.naturalWidth === 0)
      .map(i => i.getAttribute('src')),
    math_sources: document.querySelectorAll('.math, span.math, div.math').length,
    math_typeset: document.querySelectorAll('mjx-container').length,
    math_errors: [...document.querySelectorAll('mjx-merror')].map(e => e.textContent),
    mathjax_loaded: !!(window.MathJax && MathJax.version),
    links: links,
    // a Markdown table that reached the page as text: a paragraph of pipes and dashes (the
    // dashes may have become en or em dashes)
    raw_tables: [...main.querySelectorAll('p')]
      .filter(p => /^\s*\|/.test(p.textContent)
              && /\|\s*:?(-{3,}|[\u2013\u2014]+)\s*:?\|/.test(p.textContent))
      .map(p => p.textContent.slice(0, 80)),
    height: document.documentElement.scrollHeight,
    // the page is wider than the window (a phone then scrolls the whole page sideways):
    // the widest elements that stick out, outside any box that scrolls by itself
    page_width: document.documentElement.scrollWidth,
    window_width: window.innerWidth,
    too_wide: (() => {
      const w = window.innerWidth;
      const scrolls = e => { for (let p = e.parentElement; p; p = p.parentElement) {
        const o = getComputedStyle(p).overflowX;
        if (o === 'auto' || o === 'scroll' || o === 'hidden') return true; } return false; };
      return [...document.body.querySelectorAll('*')]
        .filter(e => e.getBoundingClientRect().right > w + 1 && !scrolls(e)
                && getComputedStyle(e).position !== 'fixed')
        .slice(0, 5)
        .map(e => `${e.tagName.toLowerCase()}.${[...e.classList].join('.')} ` +
                  `(${Math.round(e.getBoundingClientRect().right)} px)`);
    })(),
  };
})()
"""


def find_chromium(explicit: str | None = None) -> str | None:
    for name in ([explicit] if explicit else []) + [os.environ.get("CHROMIUM", "")] + list(
            CANDIDATES):
        if not name:
            continue
        path = name if os.path.isabs(name) else shutil.which(name)
        if path and os.access(path, os.X_OK):
            return path
    return None


class Browser:
    """A headless Chromium driven through the DevTools protocol on a pipe pair (fds 3 and 4)."""

    def __init__(self, binary: str, width: int, height: int) -> None:
        self.profile = tempfile.mkdtemp(prefix="crm-book-chromium-")
        to_chrome_r, self._to_chrome = os.pipe()
        self._from_chrome, from_chrome_w = os.pipe()

        def wire() -> None:  # in the child: fd 3 reads commands, fd 4 writes replies
            a, b = os.dup(to_chrome_r), os.dup(from_chrome_w)
            os.dup2(a, 3)
            os.dup2(b, 4)

        self.proc = subprocess.Popen(
            [binary, *FLAGS, f"--user-data-dir={self.profile}",
             f"--window-size={width},{height}", "about:blank"],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
            preexec_fn=wire, close_fds=False,
        )
        os.close(to_chrome_r)
        os.close(from_chrome_w)
        self._buffer = b""
        self._next_id = 0
        self.events: list[dict] = []
        self.session: str | None = None

    # ----------------------------------------------------------------- protocol
    def _send(self, method: str, params: dict | None = None, session: str | None = None) -> int:
        self._next_id += 1
        message = {"id": self._next_id, "method": method, "params": params or {}}
        if session:
            message["sessionId"] = session
        os.write(self._to_chrome, json.dumps(message).encode() + b"\0")
        return self._next_id

    def _read(self, timeout: float) -> dict | None:
        deadline = time.monotonic() + timeout
        while b"\0" not in self._buffer:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            ready, _, _ = select.select([self._from_chrome], [], [], left)
            if not ready:
                return None
            chunk = os.read(self._from_chrome, 1 << 20)
            if not chunk:
                raise RuntimeError("Chromium closed the DevTools pipe (did it crash?)")
            self._buffer += chunk
        raw, self._buffer = self._buffer.split(b"\0", 1)
        return json.loads(raw)

    def call(self, method: str, params: dict | None = None, session: str | None = "page",
             timeout: float = 60.0) -> dict:
        sid = self.session if session == "page" else session
        mid = self._send(method, params, sid)
        deadline = time.monotonic() + timeout
        while True:
            message = self._read(max(0.0, deadline - time.monotonic()))
            if message is None:
                raise TimeoutError(f"no reply to {method} within {timeout:.0f}s")
            if message.get("id") == mid:
                if "error" in message:
                    raise RuntimeError(f"{method}: {message['error']}")
                return message.get("result", {})
            if "method" in message:
                self.events.append(message)

    def wait_for(self, method: str, timeout: float) -> bool:
        for i, event in enumerate(self.events):
            if event.get("method") == method:
                del self.events[: i + 1]
                return True
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            message = self._read(max(0.0, deadline - time.monotonic()))
            if message is None:
                break
            if message.get("method") == method:
                return True
            if "method" in message:
                self.events.append(message)
        return False

    def drain(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            message = self._read(max(0.0, deadline - time.monotonic()))
            if message is None:
                break
            if "method" in message:
                self.events.append(message)

    # ----------------------------------------------------------------- pages
    def open_tab(self) -> None:
        target = self.call("Target.createTarget", {"url": "about:blank"}, session=None)
        attached = self.call("Target.attachToTarget",
                             {"targetId": target["targetId"], "flatten": True}, session=None)
        self.session = attached["sessionId"]
        for domain in ("Page", "Runtime", "Log", "Network"):
            self.call(f"{domain}.enable")

    def close(self) -> None:
        try:
            self._send("Browser.close")
            self.proc.wait(timeout=10)
        except Exception:
            self.proc.kill()
            self.proc.wait()
        for fd in (self._to_chrome, self._from_chrome):
            try:
                os.close(fd)
            except OSError:
                pass
        shutil.rmtree(self.profile, ignore_errors=True)


def _describe_console(params: dict) -> str:
    parts = []
    for arg in params.get("args", []):
        parts.append(str(arg.get("value", arg.get("description", arg.get("type")))))
    return " ".join(parts)


def check_page(browser: Browser, url: str, shot: Path, width: int, height: int,
               full: bool) -> dict:
    browser.events.clear()
    problems: list[str] = []
    external: list[str] = []
    requests: dict[str, str] = {}
    browser.call("Emulation.setDeviceMetricsOverride",
                 {"width": width, "height": height, "deviceScaleFactor": 1, "mobile": False})
    nav = browser.call("Page.navigate", {"url": url})
    if nav.get("errorText"):
        problems.append(f"navigation failed: {nav['errorText']}")
    if not browser.wait_for("Page.loadEventFired", timeout=60):
        problems.append("the page did not finish loading within 60 s")
    result = browser.call("Runtime.evaluate", {"expression": PAGE_CHECK, "awaitPromise": True,
                                               "returnByValue": True}, timeout=60)
    info = result.get("result", {}).get("value") or {}
    if "exceptionDetails" in result:
        problems.append(f"page check failed: {result['exceptionDetails'].get('text')}")
    browser.drain(0.2)
    for event in browser.events:
        method, params = event.get("method"), event.get("params", {})
        if method == "Network.requestWillBeSent":
            req_url = params.get("request", {}).get("url", "")
            requests[params.get("requestId", "")] = req_url
            if urlparse(req_url).scheme not in LOCAL_SCHEMES:
                external.append(req_url)
        elif method == "Network.loadingFailed":
            if params.get("canceled"):
                continue
            problems.append(f"failed to load {requests.get(params.get('requestId'), '?')}: "
                            f"{params.get('errorText')}")
        elif method == "Runtime.consoleAPICalled" and params.get("type") in ("error", "assert"):
            problems.append(f"console {params['type']}: {_describe_console(params)}")
        elif method == "Runtime.exceptionThrown":
            details = params.get("exceptionDetails", {})
            text = details.get("exception", {}).get("description") or details.get("text")
            problems.append(f"uncaught exception: {text}")
        elif method == "Log.entryAdded" and params.get("entry", {}).get("level") == "error":
            entry = params["entry"]
            text = f"{entry.get('text')} {entry.get('url', '')}".strip()
            problems.append(f"browser log error: {text}")
    for src in info.get("broken_images", []):
        problems.append(f"broken image: {src}")
    if info.get("math_sources") and not info.get("math_typeset"):
        problems.append(f"{info['math_sources']} math element(s) but MathJax typeset none "
                        f"(MathJax loaded: {info.get('mathjax_loaded')})")
    if info.get("page_width", 0) > info.get("window_width", 1e9) + 1:
        problems.append(f"the page is {info['page_width']} px wide in a {info['window_width']} "
                        f"px window (it scrolls sideways): {', '.join(info.get('too_wide', []))}")
    for text in info.get("raw_tables", []):
        problems.append(f"a Markdown table shown as raw text: {text!r}")
    for err in info.get("math_errors", []):
        problems.append(f"MathJax error: {err}")
    for link in info.get("links", []):
        parsed = urlparse(link)
        if parsed.scheme == "file":
            target = Path(unquote(parsed.path))
            if not target.exists():
                problems.append(f"link to a missing file: {target}")
    for req in external:
        problems.append(f"request to the internet: {req}")

    if full:  # a viewport as tall as the page (capped), then an ordinary capture
        page_height = min(int(info.get("height") or height), 12000)
        browser.call("Emulation.setDeviceMetricsOverride",
                     {"width": width, "height": page_height, "deviceScaleFactor": 1,
                      "mobile": False})
        browser.call("Runtime.evaluate", {"expression": "new Promise(r => setTimeout(r, 300))",
                                          "awaitPromise": True})
    shot.parent.mkdir(parents=True, exist_ok=True)
    data = browser.call("Page.captureScreenshot", {"format": "png"})["data"]
    shot.write_bytes(base64.b64decode(data))
    info.pop("links", None)
    return {"url": url, "screenshot": str(shot), "problems": problems,
            "external_requests": external, **info}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--build", type=Path, default=ROOT / "book" / "_build",
                        help="the _build folder of scripts/build_book.py (default book/_build)")
    parser.add_argument("--chromium", help="the browser binary (default: found on PATH)")
    parser.add_argument("--screenshots", type=Path, help="default: <build>/screenshots")
    parser.add_argument("--width", type=int, default=1280)
    parser.add_argument("--height", type=int, default=900)
    parser.add_argument("--full", action="store_true", help="full-page screenshots")
    parser.add_argument("pages", nargs="*", help="only these pages (e.g. intro api/crm.label)")
    args = parser.parse_args(argv)

    binary = find_chromium(args.chromium)
    if binary is None:
        print("no Chromium found (apt-get install chromium, or --chromium PATH)")
        return 2
    build = args.build.resolve()
    html = build / "html"
    manifest_path = build / "crm-book.json"
    if not manifest_path.is_file():
        print(f"{manifest_path} not found: build the book first (python scripts/build_book.py)")
        return 1
    manifest = json.loads(manifest_path.read_text())
    pages = args.pages or manifest["pages"]
    shots = (args.screenshots or build / "screenshots").resolve()
    shutil.rmtree(shots, ignore_errors=True)
    shots.mkdir(parents=True)

    start = time.perf_counter()
    failures = 0
    reports = []
    browser = Browser(binary, args.width, args.height)
    try:
        browser.open_tab()
        for page in pages:
            path = html / f"{page}.html"
            if not path.is_file():
                reports.append({"page": page, "problems": [f"missing page {path}"]})
                print(f"FAIL {page}: missing page {path}")
                failures += 1
                continue
            report = check_page(browser, path.as_uri(), shots / f"{page.replace('/', '__')}.png",
                                args.width, args.height, args.full)
            report["page"] = page
            reports.append(report)
            status = "FAIL" if report["problems"] else "ok  "
            failures += bool(report["problems"])
            math = (f", math {report.get('math_typeset')}/{report.get('math_sources')}"
                    if report.get("math_sources") else "")
            print(f"{status} {page}: {report.get('title')!r}, {report.get('images', 0)} image(s)"
                  f"{math}")
            for problem in report["problems"]:
                print(f"       {problem}")
    finally:
        browser.close()
    summary = {"chromium": binary, "pages": len(pages), "failed": failures,
               "missing_chapters": manifest.get("missing_chapters", []),
               "seconds": round(time.perf_counter() - start, 1), "reports": reports}
    (shots / "report.json").write_text(json.dumps(summary, indent=1))
    print(f"\n{len(pages)} page(s) checked in {summary['seconds']}s, {failures} with problems; "
          f"screenshots in {shots}")
    if summary["missing_chapters"]:
        print("chapters not in the book yet: " + ", ".join(summary["missing_chapters"]))
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
