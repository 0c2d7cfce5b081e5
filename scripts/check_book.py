"""Open every page of the built book in headless Chromium and fail on what a reader would see broken.

    python scripts/check_book.py _build/html [--screenshots _build/screenshots]

The book is served from localhost; every other host is unreachable for the browser (so a page
that needs a CDN fails here, as it would offline). For each page the check fails on: a page that
does not load (HTTP error), a resource that fails to load (image, script, font...), a broken
image, a JavaScript exception, an error output of a notebook cell, maths that MathJax did not
typeset, a chapter (``notebooks/*``) without figures, a kernel-free slider that does not
switch its figure, a code block, output or table wider than its column at a 1280 px window
(notes only with ``--allow-wide``), a word of a table cell broken across two lines (other than at
a space, a hyphen, a slash or a comma), a figure whose smallest text is shown smaller than the
page's smallest body text (from the PNG's dpi, the width it is shown at and
``minirt.plotting.SMALLEST_FONT_PT``), one cell's printout split over several boxes, the
same figure twice on a page, a code cell of more than 40 lines shown unfolded and a printout of more
than 15 lines. "Wider than its column" means either that a block scrolls sideways or that it sticks
out of the text column (``article``). A screenshot of every whole page is saved for review, with the
theme's sticky header and sidebars put in the flow first, so that no piece of the stitched picture
shows them over the content.

Chromium comes from the Debian package (``apt-get install -y chromium``); Playwright drives it
(``executable_path``; no browser download).
"""
from __future__ import annotations

import argparse
import functools
import http.server
import io
import json
import re
import shutil
import sys
import threading
from pathlib import Path

from playwright.sync_api import sync_playwright

from minirt.plotting import SMALLEST_FONT_PT

CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run", "--hide-scrollbars",
                 "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1"]
VIEWPORT = {"width": 1280, "height": 900}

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


MAX_CODE_LINES = 40      # a longer code cell is folded (hide-input) or its helpers live in minirt
MAX_PRINTOUT_LINES = 15  # a longer printout is a table or a figure
SCREEN_PX = 800          # a screen of a 1280 x 800 window: a page's length is measured in these
MAX_SCREENS = 16         # a chapter (notebooks/NN_*.html) fits this many screens; the report's pages are longer
MAX_SHOWN_CODE = 90      # and shows at most this many lines of code (folded cells not counted)

# What a reader notices at a 1280 px window: blocks that scroll sideways, table words broken mid-word,
# figures whose text is shrunk below a readable size, one cell's printout split into several boxes, the
# same figure twice on a page.
LAYOUT_CHECKS = r"""
(async () => {
  const text = el => (el.innerText || el.getAttribute('alt') || '').trim().split('\n')[0].slice(0, 70);
  // folded away (a closed <details>: a solution, a hide-input cell) or not drawn at all
  const hidden = el => el.offsetParent === null || el.closest('details:not([open])') !== null
      || (el.checkVisibility && !el.checkVisibility());
  const wide = [];
  const article = document.querySelector('article');
  let column = null;  // the text column: the article's content box
  if (article) {
    const box = article.getBoundingClientRect(), style = getComputedStyle(article);
    const left = box.left + parseFloat(style.paddingLeft), right = box.right - parseFloat(style.paddingRight);
    column = {left, right, width: right - left};
  }
  for (const el of document.querySelectorAll('article pre, article table, article .cell_output .output')) {
    if (el.closest('.minirt-slider-gallery') || hidden(el)) continue;
    if (el.scrollWidth > el.clientWidth + 2) {
      wide.push(`${el.tagName.toLowerCase()} ${el.scrollWidth} > ${el.clientWidth} px: "${text(el)}"`);
      continue;
    }
    // a block that does not scroll may still stick out of the column (a table wider than its container)
    const box = el.getBoundingClientRect();
    if (column && (box.right > column.right + 2 || box.left < column.left - 2))
      wide.push(`${el.tagName.toLowerCase()} ${Math.round(box.width)} px in a ${Math.round(column.width)} px column: "${text(el)}"`);
  }
  // code shown on the page: a cell of more than MAX_CODE_LINES lines is hidden (hide-input) or moved into
  // the library; a printout of more than MAX_PRINTOUT_LINES lines becomes a table or a figure
  const longCode = [], longPrintouts = [], harness = [];
  let codeShown = 0;  // lines of code a reader sees on the page (folded cells not counted)
  for (const el of document.querySelectorAll('article .cell_input pre')) {
    if (hidden(el)) continue;
    const lines = el.innerText.replace(/\n$/, '').split('\n').length;
    codeShown += lines;
    if (lines > MAX_CODE_LINES) longCode.push(`${lines} lines: "${text(el)}"`);
    if (/NBVAL_/.test(el.innerText)) harness.push(text(el));  // a test harness's comment, shown to a reader
  }
  let tables = 0, tableRows = 0;
  for (const table of document.querySelectorAll('article table')) {
    if (hidden(table)) continue;
    tables += 1;
    tableRows += table.querySelectorAll('tbody tr').length;
  }
  const screens = document.documentElement.scrollHeight / SCREEN_PX;
  for (const el of document.querySelectorAll('article .cell_output .output.stream pre, article .cell_output .output.text_plain pre')) {
    if (hidden(el)) continue;
    const lines = el.innerText.replace(/\n$/, '').split('\n').length;
    if (lines > MAX_PRINTOUT_LINES) longPrintouts.push(`${lines} lines: "${text(el)}"`);
  }
  const broken = [];  // a word of a table cell split over two lines: "SpaceInvade / rs"
  for (const cell of document.querySelectorAll('article table td')) {
    if (hidden(cell)) continue;
    const walker = document.createTreeWalker(cell, NodeFilter.SHOW_TEXT);
    for (let n = walker.nextNode(); n; n = walker.nextNode()) {
      for (const m of n.textContent.matchAll(/[^\s\-\u2013\u2014\/,]+/g)) {  // breaks at these are fine
        const range = document.createRange();
        range.setStart(n, m.index);
        range.setEnd(n, m.index + m[0].length);
        const lines = new Set([...range.getClientRects()].filter(r => r.width > 0).map(r => Math.round(r.top)));
        if (lines.size > 1) broken.push(m[0]);
      }
    }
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
  let bodyPx = Infinity;  // the smallest text a reader is asked to read on the page (code: 12 px)
  const walker = document.createTreeWalker(document.querySelector('article') || document.body, NodeFilter.SHOW_TEXT);
  for (let n = walker.nextNode(); n; n = walker.nextNode()) {
    const el = n.parentElement;
    if (n.textContent.trim() && el && el.offsetParent !== null && !el.closest('.headerlink'))
      bodyPx = Math.min(bodyPx, parseFloat(getComputedStyle(el).fontSize));
  }
  const images = [];
  for (const img of document.querySelectorAll('article img')) {
    if (!(img.naturalWidth > 0) || img.offsetParent === null) continue;
    const src = img.currentSrc || img.src;
    images.push({key: src.length + ':' + src.slice(-200), name: text(img) || src.slice(-40), natural: img.naturalWidth,
                 shown: img.clientWidth, dpi: src.includes('image/png') || src.endsWith('.png') ? await dpi(src) : null});
  }
  return JSON.stringify({wide, broken, split, images, longCode, longPrintouts, harness, codeShown, tables,
                         tableRows, screens, bodyPx: Number.isFinite(bodyPx) ? bodyPx : null});
})()
""".replace("MAX_CODE_LINES", str(MAX_CODE_LINES)).replace("MAX_PRINTOUT_LINES", str(MAX_PRINTOUT_LINES)).replace(
    "SCREEN_PX", str(SCREEN_PX))


def layout_problems(rel: str, info: dict, allow_wide: bool = False) -> list[str]:
    """The problems :data:`LAYOUT_CHECKS` found on one page (with ``allow_wide``, blocks wider than
    their column are printed as notes, not counted)."""
    wide = [f"{rel}: wider than its column (scrolls sideways): {w}" for w in info["wide"]]
    if allow_wide:
        for line in wide:
            print(f"  note: {line}", file=sys.stderr)
        wide = []
    problems = wide + [f"{rel}: one cell's output split over several boxes: \"{s}\"" for s in info["split"]]
    problems += [f"{rel}: a code cell shown with more than {MAX_CODE_LINES} lines (hide it, or move it into "
                 f"minirt): {c}" for c in info.get("longCode", [])]
    problems += [f"{rel}: a printout of more than {MAX_PRINTOUT_LINES} lines (make it a table or a figure): {p}"
                 for p in info.get("longPrintouts", [])]
    problems += [f"{rel}: a test harness's comment (NBVAL_...) shown in a code cell: use the cell tag "
                 f"nbval-ignore-output, or remove the cell from the page: \"{h}\"" for h in info.get("harness", [])]
    if info.get("broken"):
        words = sorted(set(info["broken"]))
        problems.append(f"{rel}: {len(info['broken'])} word(s) of a table broken across two lines: "
                        + ", ".join(f'"{w}"' for w in words[:8]) + (", ..." if len(words) > 8 else ""))
    seen = {}
    min_px = info.get("bodyPx") or 12.0
    for img in info["images"]:
        if img["dpi"]:
            # the figure's smallest font (SMALLEST_FONT_PT, enforced by tests/test_plotting.py) as shown
            shown_px = SMALLEST_FONT_PT / 72 * img["dpi"] * img["shown"] / img["natural"]
            if shown_px < min_px - 0.05:
                problems.append(f"{rel}: figure text shown at {shown_px:.1f} px, smaller than the page's {min_px:g} px "
                                f"body text ({img['natural']} px wide at {img['dpi']:.0f} dpi, shown {img['shown']} px): "
                                f"{img['name']}")
        if img["key"] in seen:
            problems.append(f"{rel}: the same figure twice on the page: {img['name']}")
        seen[img["key"]] = True
    return problems


def chapter_problems(rel: str, layout: dict) -> list[str]:
    """A chapter page (``notebooks/NN_*.html``; not the reproduction report's pages) longer than
    :data:`MAX_SCREENS` screens, or showing more than :data:`MAX_SHOWN_CODE` lines of code."""
    if not re.fullmatch(r"notebooks/[0-9]+_[^/]+\.html", rel):
        return []
    problems = []
    if layout["screens"] > MAX_SCREENS:
        problems.append(f"{rel}: {layout['screens']:.1f} screens of {SCREEN_PX} px, more than a chapter's {MAX_SCREENS}: "
                        "move reviewer material to the reproduction report")
    if layout["codeShown"] > MAX_SHOWN_CODE:
        problems.append(f"{rel}: {layout['codeShown']} lines of code shown, more than a chapter's {MAX_SHOWN_CODE}: "
                        "fold plot and table code (hide-input) or move it into minirt")
    return problems


class QuietHandler(http.server.SimpleHTTPRequestHandler):
    def log_message(self, *args):
        pass


def serve(root: Path) -> tuple[http.server.ThreadingHTTPServer, int]:
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), functools.partial(QuietHandler, directory=str(root)))
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return server, server.server_address[1]


# A sticky or fixed element (the theme's header, its sidebars, a back-to-top button) is drawn in every
# tile of a scrolled screenshot, so it would be pasted over the content mid-page: make it part of the flow
# (sticky: static) or take it out (fixed: hidden) first. Returns what is still sticky or fixed and visible.
UNSTICK = r"""
(() => {
  const positioned = () => [...document.querySelectorAll('body *')].filter(el => {
    const p = getComputedStyle(el).position;
    return (p === 'sticky' || p === 'fixed') && el.getClientRects().length > 0;
  });
  for (const el of positioned()) {
    if (getComputedStyle(el).position === 'sticky') el.style.setProperty('position', 'static', 'important');
    else el.style.setProperty('visibility', 'hidden', 'important');
  }
  return positioned().filter(el => getComputedStyle(el).visibility !== 'hidden')
      .map(el => el.tagName.toLowerCase() + (el.className ? '.' + String(el.className).split(' ')[0] : '')).slice(0, 5);
})()
"""


def save_screenshot(page, shot: Path, tile: int = 4000) -> list[str]:
    """The whole page as one PNG, however long: the viewport is made ``tile`` px high and scrolled down
    the page (Chromium draws at most about 16,000 px at once), and the pieces are stitched. Sticky and
    fixed elements are taken out of the way first (:data:`UNSTICK`), as they would be drawn in every
    piece; the check runs before this, on the page as a reader sees it. Returns the elements that
    stayed sticky or fixed (each is drawn over the content in the picture): none, normally."""
    from PIL import Image

    left = page.evaluate(UNSTICK)
    height = page.evaluate("() => document.documentElement.scrollHeight")
    view = min(tile, height)
    page.set_viewport_size({"width": VIEWPORT["width"], "height": view})
    sheet = Image.new("RGB", (VIEWPORT["width"], height), "white")
    try:
        for top in sorted({min(k * view, height - view) for k in range(-(-height // view))}):
            scrolled = page.evaluate("top => { window.scrollTo(0, top); return window.scrollY; }", top)
            page.wait_for_timeout(150)
            sheet.paste(Image.open(io.BytesIO(page.screenshot())).convert("RGB"), (0, int(scrolled)))
    finally:
        page.set_viewport_size(VIEWPORT)
    shot.parent.mkdir(parents=True, exist_ok=True)
    sheet.save(shot, compress_level=6)  # optimize=True took 6 s on the longest page, for 2 % less
    return left


class PageCheck:
    """One page's check in two halves, so that the next page loads (and settles) while this one is
    inspected: :meth:`start` opens the page in its tab with the listeners on, :meth:`finish` waits
    until ``settle`` seconds after its load event, inspects it and saves its screenshot."""

    def __init__(self, page, url: str, rel: str):
        self.page, self.url, self.rel, self.problems = page, url, rel, []
        self.listeners = {"response": self.on_response, "requestfailed": self.on_failed, "pageerror": self.on_error}

    def on_response(self, response):
        if response.status >= 400 and not response.url.endswith("/favicon.ico"):  # the browser's, not the page's
            self.problems.append(f"{self.rel}: HTTP {response.status} for {response.url[:120]}")

    def on_failed(self, request):
        self.problems.append(f"{self.rel}: failed to load a resource ({request.failure}, {request.resource_type})")

    def on_error(self, error):
        self.problems.append(f"{self.rel}: JavaScript error: {str(error)[:200]}")

    def start(self) -> "PageCheck":
        for event, listener in self.listeners.items():
            self.page.on(event, listener)
        self.error = None
        try:
            self.page.goto(self.url, wait_until="commit", timeout=60_000)
        except Exception as error:  # a refused connection
            self.error = error
        return self

    def finish(self, shot: Path | None, settle: float, allow_wide: bool = False) -> list[str]:
        page, rel, problems = self.page, self.rel, self.problems
        layout = {"screens": 0.0, "codeShown": 0, "tables": 0, "tableRows": 0}
        try:
            try:
                if self.error is not None:
                    raise self.error
                page.wait_for_load_state("load", timeout=60_000)
            except Exception as error:  # a timeout or a refused connection
                return [f"{rel}: did not finish loading ({str(error).splitlines()[0][:120]})"]
            # MathJax and the widget manager run after the load event: give them `settle` seconds from it
            since_load = page.evaluate("() => Date.now() - performance.timing.loadEventEnd")
            page.wait_for_timeout(max(0.0, settle * 1000 - since_load))
            info = json.loads(page.evaluate(PAGE_CHECKS))
            if info["broken"]:
                problems.append(f"{rel}: broken images {info['broken']}")
            if info["errors"]:
                problems.append(f"{rel}: {info['errors']} error output(s) of notebook cells")
            if info["math"] and (not info["typeset"] or info["rawMath"]):
                problems.append(f"{rel}: maths not typeset ({info['rawMath']} of {info['math']} left raw)")
            if rel.startswith("notebooks/") and info["figures"] == 0:
                problems.append(f"{rel}: a chapter without figures")
            layout = json.loads(page.evaluate(LAYOUT_CHECKS))
            problems += layout_problems(rel, layout, allow_wide) + chapter_problems(rel, layout)
            if info["galleries"]:
                switched = json.loads(page.evaluate(GALLERY_CHECK))
                if not all(switched):
                    problems.append(f"{rel}: a kernel-free slider did not switch its figure ({switched})")
            if shot is not None:
                stuck = save_screenshot(page, shot)
                if stuck:
                    problems.append(f"{rel}: sticky or fixed elements drawn over the content of the screenshot: {stuck}")
        finally:
            for event, listener in self.listeners.items():
                page.remove_listener(event, listener)
        status = "ok" if not problems else "FAIL"
        print(f"{status:4} {rel}: {layout['screens']:.1f} screens, {layout['codeShown']} code lines shown, "
              f"{info['figures']} figures, {layout['tables']} tables ({layout['tableRows']} rows), {info['typeset']} "
              f"maths, {info['widgets']} widgets, {info['galleries']} kernel-free sliders"
              + (f" -> {shot}" if shot else ""), flush=True)
        return problems


def check_student_edition(full: Path, student: Path) -> list[str]:
    """The student edition has every page and exercise of the full book, no solution, no teacher's page,
    and no sentence saying that solutions are folded under the exercises."""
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
    # the teacher's page (how the hidden tests work, where the solutions are built) is not for students,
    # and no page of this edition may promise solutions it does not have
    if (student / "book" / "course.html").exists():
        problems.append("student edition: it holds the teacher's page book/course.html")
    for page in sorted(student.rglob("*.html")):
        rel = page.relative_to(student).as_posix()
        if rel.startswith("_"):
            continue
        text = re.sub(r"<[^>]+>", " ", page.read_text(errors="replace"))
        if re.search(r"solutions?\s+(are|is)\s+folded", text, re.I):
            problems.append(f"student edition: {rel} says solutions are folded away")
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
    problems = []
    try:
        with sync_playwright() as playwright:
            browser = playwright.chromium.launch(executable_path=args.chromium, args=CHROMIUM_ARGS)
            tabs = [browser.new_page(viewport=VIEWPORT), browser.new_page(viewport=VIEWPORT)]
            # two tabs: page k+1 loads and settles in one while page k is inspected in the other
            started = PageCheck(tabs[0], f"http://127.0.0.1:{port}/{pages[0]}", pages[0]).start() if pages else None
            for k, rel in enumerate(pages):
                current = started
                if k + 1 < len(pages):
                    started = PageCheck(tabs[(k + 1) % 2], f"http://127.0.0.1:{port}/{pages[k + 1]}",
                                        pages[k + 1]).start()
                shot = (args.screenshots / (rel.replace("/", "__").removesuffix(".html") + ".png")
                        if args.screenshots else None)
                problems += current.finish(shot, args.settle, args.allow_wide)
            browser.close()
    finally:
        server.shutdown()
    if args.student is not None:
        problems += check_student_edition(args.html, args.student)
    for p in problems:
        print("  " + p, file=sys.stderr)
    print(f"{len(pages)} pages checked, {len(problems)} problem(s)", file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
