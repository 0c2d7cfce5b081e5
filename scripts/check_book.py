"""Open every page of the built book in headless Chromium and fail on what a reader would see broken.

    python scripts/check_book.py _build/html [--screenshots _build/screenshots]

The book is served from localhost; every other host is unreachable for the browser (so a page
that needs a CDN fails here, as it would offline). For each page the check fails on: a page that
does not load (HTTP error), a resource that fails to load (image, script, font...), a broken
image, a JavaScript exception, an error output of a notebook cell, maths that MathJax did not
typeset, a chapter (``notebooks/*``) without figures, a kernel-free slider that does not
switch its figure, a code block, output or table wider than its column at a 1280 px window
(notes only with ``--allow-wide``), a figure whose smallest text is shown below 8.5 px (from the
PNG's dpi and the width it is shown at), one cell's printout split over several boxes, and the
same figure twice on a page. A screenshot of every whole page is saved for review.

Chromium comes from the Debian package (``apt-get install -y chromium``); the DevTools protocol
is spoken over a websocket (the ``websockets`` package).
"""
from __future__ import annotations

import argparse
import base64
import functools
import http.server
import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request
from pathlib import Path

from websockets.sync.client import connect

CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync", "--no-first-run", "--hide-scrollbars",
                  "--window-size=1280,900",
                  "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1"]

PAGE_CHECKS = r"""
(() => {
  const broken = [...document.images].filter(i => !(i.complete && i.naturalWidth > 0)).map(i => i.src.slice(0, 100));
  const errors = document.querySelectorAll('.cell_output .output.traceback, .cell_output .output.error').length;
  const figures = document.querySelectorAll('.cell_output img').length;
  const math = document.querySelectorAll('.math, span.math, div.math').length;
  const typeset = document.querySelectorAll('mjx-container').length;
  const rawMath = [...document.querySelectorAll('.math')].filter(e => !e.querySelector('mjx-container')).length;
  const galleries = document.querySelectorAll('.minirt-slider-gallery').length;
  const widgets = document.querySelectorAll('.jupyter-widgets, .widget-interact').length;
  const title = document.title;
  return JSON.stringify({broken, errors, figures, math, typeset, rawMath, galleries, widgets, title});
})()
"""

GALLERY_CHECK = r"""
(() => {
  const results = [];
  for (const g of document.querySelectorAll('.minirt-slider-gallery')) {
    const img = g.querySelector('img');
    const input = g.querySelector('input[type=range]');
    const before = img.src;
    input.value = String((Number(input.value) + 1) % (Number(input.max) + 1));
    input.dispatchEvent(new Event('input'));
    results.push(img.src !== before && img.src.startsWith('data:image/png'));
  }
  return JSON.stringify(results);
})()
"""


# What a reader notices at a 1280 px window: blocks that scroll sideways, figures whose text is shrunk
# below a readable size, one cell's printout split into several boxes, the same figure twice on a page.
LAYOUT_CHECKS = r"""
(async () => {
  const text = el => (el.innerText || el.getAttribute('alt') || '').trim().split('\n')[0].slice(0, 70);
  const wide = [];
  for (const el of document.querySelectorAll('article pre, article table, article .cell_output .output')) {
    if (el.closest('.minirt-slider-gallery') || el.offsetParent === null) continue;  // hidden: a folded solution
    if (el.scrollWidth > el.clientWidth + 2) wide.push(`${el.tagName.toLowerCase()} ${el.scrollWidth} > ${el.clientWidth} px: "${text(el)}"`);
  }
  const split = [...document.querySelectorAll('article .cell_output')]
      .filter(o => o.querySelectorAll(':scope > .output.stream').length > 1).map(o => text(o));
  async function dpi(src) {  // the PNG's pHYs chunk: pixels per metre, as matplotlib writes it
    try {
      const b = new Uint8Array(await (await fetch(src)).arrayBuffer());
      const u32 = p => ((b[p] << 24) | (b[p + 1] << 16) | (b[p + 2] << 8) | b[p + 3]) >>> 0;
      for (let p = 8; p + 8 < b.length;) {
        const len = u32(p), type = String.fromCharCode(b[p + 4], b[p + 5], b[p + 6], b[p + 7]);
        if (type === 'pHYs') return b[p + 16] === 1 ? u32(p + 8) * 0.0254 : null;
        if (type === 'IDAT') return null;
        p += 12 + len;
      }
    } catch (e) {}
    return null;
  }
  const images = [];
  for (const img of document.querySelectorAll('article img')) {
    if (!(img.naturalWidth > 0) || img.offsetParent === null) continue;
    const src = img.currentSrc || img.src;
    images.push({key: src.length + ':' + src.slice(-200), name: text(img) || src.slice(-40), natural: img.naturalWidth,
                 shown: img.clientWidth, dpi: src.includes('image/png') || src.endsWith('.png') ? await dpi(src) : null});
  }
  return JSON.stringify({wide, split, images});
})()
"""
MIN_TEXT_PX = 8.5   # the smallest text of a figure, as shown, in CSS pixels
SMALLEST_FONT_PT = 8  # the smallest font of the book's figure style (legends; minirt.plotting.STYLE)


def layout_problems(rel: str, info: dict, allow_wide: bool = False) -> list[str]:
    """The problems :data:`LAYOUT_CHECKS` found on one page (with ``allow_wide``, blocks wider than
    their column are printed as notes, not counted)."""
    wide = [f"{rel}: wider than its column (scrolls sideways): {w}" for w in info["wide"]]
    if allow_wide:
        for line in wide:
            print(f"  note: {line}", file=sys.stderr)
        wide = []
    problems = wide + [f"{rel}: one cell's output split over several boxes: \"{s}\"" for s in info["split"]]
    seen = {}
    for img in info["images"]:
        if img["dpi"]:
            shown_px = SMALLEST_FONT_PT / 72 * img["dpi"] * img["shown"] / img["natural"]
            if shown_px < MIN_TEXT_PX:
                problems.append(f"{rel}: figure text shown at {shown_px:.1f} px < {MIN_TEXT_PX} px "
                                f"({img['natural']} px wide at {img['dpi']:.0f} dpi, shown {img['shown']} px): {img['name']}")
        if img["key"] in seen:
            problems.append(f"{rel}: the same figure twice on the page: {img['name']}")
        seen[img["key"]] = True
    return problems


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class QuietHandler(http.server.SimpleHTTPRequestHandler):
    def log_message(self, *args):
        pass


def serve(root: Path) -> tuple[http.server.ThreadingHTTPServer, int]:
    port = free_port()
    handler = functools.partial(QuietHandler, directory=str(root))
    server = http.server.ThreadingHTTPServer(("127.0.0.1", port), handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return server, port


class Page:
    """One browser tab, driven over the DevTools protocol."""

    def __init__(self, ws_url: str):
        self._connection = connect(ws_url, max_size=2 ** 28, open_timeout=30)
        self.ws = self._connection.__enter__()
        self.next_id = 0
        self.events: list[dict] = []
        for method in ("Page.enable", "Runtime.enable", "Network.enable", "Log.enable"):
            self.call(method)

    def call(self, method: str, timeout: float = 60, **params):
        self.next_id += 1
        my_id = self.next_id
        self.ws.send(json.dumps({"id": my_id, "method": method, "params": params}))
        deadline = time.time() + timeout
        while time.time() < deadline:
            msg = json.loads(self.ws.recv(timeout=max(0.1, deadline - time.time())))
            if msg.get("id") == my_id:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg.get("result", {})
            self.events.append(msg)
        raise TimeoutError(method)

    def wait_for(self, method: str, timeout: float = 60) -> bool:
        deadline = time.time() + timeout
        while time.time() < deadline:
            if any(e.get("method") == method for e in self.events):
                return True
            try:
                self.events.append(json.loads(self.ws.recv(timeout=max(0.1, deadline - time.time()))))
            except TimeoutError:
                return False
        return False

    def drain(self, seconds: float) -> None:
        deadline = time.time() + seconds
        while time.time() < deadline:
            try:
                self.events.append(json.loads(self.ws.recv(timeout=max(0.05, deadline - time.time()))))
            except TimeoutError:
                return

    def evaluate(self, expression: str):
        result = self.call("Runtime.evaluate", expression=expression, returnByValue=True, awaitPromise=True)
        return json.loads(result["result"]["value"])


def save_screenshot(page: Page, shot: Path, tile: int = 4000) -> None:
    """The whole page as one PNG, however long: the viewport is made ``tile`` px high and scrolled down
    the page (Chromium draws at most about 16,000 px at once), and the pieces are stitched."""
    import io

    from PIL import Image

    metrics = page.call("Page.getLayoutMetrics")
    width = int(metrics["cssLayoutViewport"]["clientWidth"])
    height = int(metrics["cssContentSize"]["height"])
    view = min(tile, height)
    page.call("Emulation.setDeviceMetricsOverride", width=width, height=view, deviceScaleFactor=1, mobile=False)
    sheet = Image.new("RGB", (width, height), "white")
    try:
        for top in sorted({min(k * view, height - view) for k in range(-(-height // view))}):
            page.evaluate(f"JSON.stringify(window.scrollTo(0, {top}) || 0)")
            page.drain(0.15)
            scrolled = page.evaluate("JSON.stringify(window.scrollY)")
            data = page.call("Page.captureScreenshot", format="png")["data"]
            sheet.paste(Image.open(io.BytesIO(base64.b64decode(data))).convert("RGB"), (0, int(scrolled)))
    finally:
        page.call("Emulation.clearDeviceMetricsOverride")
    shot.parent.mkdir(parents=True, exist_ok=True)
    sheet.save(shot, optimize=True)


def check_page(page: Page, url: str, rel: str, shot: Path | None, settle: float, allow_wide: bool = False) -> list[str]:
    page.events.clear()
    page.call("Page.navigate", url=url)
    problems = []
    if not page.wait_for("Page.loadEventFired", timeout=60):
        return [f"{rel}: did not finish loading"]
    page.drain(settle)  # MathJax and the widget manager run after the load event
    for e in page.events:
        m, p = e.get("method"), e.get("params", {})
        if m == "Network.responseReceived" and p["response"]["status"] >= 400 \
                and not p["response"]["url"].endswith("/favicon.ico"):  # asked for by the browser, not the page
            problems.append(f"{rel}: HTTP {p['response']['status']} for {p['response']['url'][:120]}")
        elif m == "Network.loadingFailed" and not p.get("canceled"):
            problems.append(f"{rel}: failed to load a resource ({p.get('errorText')}, {p.get('type')})")
        elif m == "Runtime.exceptionThrown":
            d = p["exceptionDetails"]
            text = d.get("exception", {}).get("description") or d.get("text")
            problems.append(f"{rel}: JavaScript error: {str(text)[:200]} ({d.get('url', '')[-60:]})")
    info = page.evaluate(PAGE_CHECKS)
    if info["broken"]:
        problems.append(f"{rel}: broken images {info['broken']}")
    if info["errors"]:
        problems.append(f"{rel}: {info['errors']} error output(s) of notebook cells")
    if info["math"] and (not info["typeset"] or info["rawMath"]):
        problems.append(f"{rel}: maths not typeset ({info['rawMath']} of {info['math']} left raw)")
    if rel.startswith("notebooks/") and info["figures"] == 0:
        problems.append(f"{rel}: a chapter without figures")
    problems += layout_problems(rel, page.evaluate(LAYOUT_CHECKS), allow_wide)
    if info["galleries"]:
        switched = page.evaluate(GALLERY_CHECK)
        if not all(switched):
            problems.append(f"{rel}: a kernel-free slider did not switch its figure ({switched})")
    if shot is not None:
        save_screenshot(page, shot)
    status = "ok" if not problems else "FAIL"
    print(f"{status:4} {rel}: {info['figures']} figures, {info['typeset']} maths, {info['widgets']} widgets, "
          f"{info['galleries']} kernel-free sliders" + (f" -> {shot}" if shot else ""), flush=True)
    return problems


def check_student_edition(full: Path, student: Path) -> list[str]:
    """The student edition has every page and exercise of the full book, and no solution."""
    problems = []
    for page in sorted(full.rglob("*.html")):
        rel = page.relative_to(full).as_posix()
        text = page.read_text(errors="replace")
        exercises = text.count('class="exercise admonition')
        if not exercises:
            continue
        other = student / rel
        if not other.exists():
            problems.append(f"student edition: {rel} is missing")
            continue
        theirs = other.read_text(errors="replace")
        if theirs.count('class="exercise admonition') != exercises:
            problems.append(f"student edition: {rel} lost exercises")
        if 'class="solution' in theirs:
            problems.append(f"student edition: {rel} still shows solutions")
    print(f"student edition: checked against {full}", flush=True)
    return problems


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("html", type=Path, help="the built book, e.g. _build/html")
    parser.add_argument("--screenshots", type=Path, default=None, help="folder for one PNG per page")
    parser.add_argument("--settle", type=float, default=2.0, help="seconds to wait after each load")
    parser.add_argument("--chromium", default=shutil.which("chromium") or shutil.which("chromium-browser"))
    parser.add_argument("--allow-wide", action="store_true",
                        help="report blocks wider than their column as notes instead of failing on them")
    parser.add_argument("--student", type=Path, default=None,
                        help="also check that this build (make book-student) has the exercises but no solutions")
    args = parser.parse_args(argv)
    if not (args.html / "index.html").exists():
        parser.error(f"{args.html} has no index.html: build the book first (make book)")
    if not args.chromium:
        parser.error("no chromium on PATH: apt-get install -y chromium")
    pages = sorted(p.relative_to(args.html).as_posix() for p in args.html.rglob("*.html")
                   if not p.relative_to(args.html).parts[0].startswith("_")
                   and p.name not in ("search.html", "genindex.html", "py-modindex.html", "index.html"))
    server, port = serve(args.html)
    profile = tempfile.mkdtemp(prefix="minirt-chromium-")
    proc = subprocess.Popen([args.chromium, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", "--remote-debugging-port=0",
                             "about:blank"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    problems = []
    try:
        port_file = Path(profile) / "DevToolsActivePort"
        for _ in range(300):
            if port_file.exists() and port_file.read_text().strip():
                break
            time.sleep(0.1)
        else:
            raise SystemExit("chromium did not start")
        debug_port = int(port_file.read_text().split()[0])
        req = urllib.request.Request(f"http://127.0.0.1:{debug_port}/json/new?about:blank", method="PUT")
        target = json.loads(urllib.request.urlopen(req, timeout=30).read())
        page = Page(target["webSocketDebuggerUrl"])
        for rel in pages:
            shot = args.screenshots / (rel.replace("/", "__").removesuffix(".html") + ".png") if args.screenshots else None
            problems += check_page(page, f"http://127.0.0.1:{port}/{rel}", rel, shot, args.settle, args.allow_wide)
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
        server.shutdown()
        shutil.rmtree(profile, ignore_errors=True)
    if args.student is not None:
        problems += check_student_edition(args.html, args.student)
    for p in problems:
        print("  " + p, file=sys.stderr)
    print(f"{len(pages)} pages checked, {len(problems)} problem(s)", file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
