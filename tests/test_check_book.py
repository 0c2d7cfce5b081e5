"""The browser check of the book fails on what a reader would notice: here a printout too wide for the
column, a table word broken mid-word, a figure shrunk until its text is smaller than the page's smallest
text (12 px code), and the same figure twice."""

import base64
import importlib.util
import io
import shutil
from pathlib import Path

import matplotlib
import pytest

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from minirt.plotting import SMALLEST_FONT_PT  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


def load_check_book():
    spec = importlib.util.spec_from_file_location("check_book", ROOT / "scripts" / "check_book.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def png(width_in: float) -> str:
    fig, ax = plt.subplots(figsize=(width_in, 2))
    ax.plot([0, 1], [0, 1], label="a legend")
    ax.legend(fontsize=SMALLEST_FONT_PT)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode()


def page(body: str) -> str:
    return (f"<!doctype html><html><head><title>t</title><style>article {{ width: 600px; }} pre {{ font-size: 12px; }}</style></head>"
            f"<body><article>{body}</article></body></html>")


@pytest.mark.skipif(CHROMIUM is None, reason="needs chromium (apt-get install -y chromium)")
def test_check_book_fails_on_a_wide_output_a_shrunk_figure_and_a_repeated_one(tmp_path, capsys):
    check_book = load_check_book()
    (tmp_path / "index.html").write_text(page("home"))
    book = tmp_path / "book"
    book.mkdir()
    small, big = png(5), png(20)
    narrow = '<table style="width: 90px; table-layout: fixed"><tr><td style="overflow-wrap: anywhere">{}</td></tr></table>'
    (book / "good.html").write_text(page(
        f'<div class="cell_output"><pre>{"x" * 40}</pre></div><img src="{small}">'
        + narrow.format("short words, a-b-c-d-e-f-g/h/i/j/k/l wrap")))  # at spaces, hyphens, slashes
    (book / "bad.html").write_text(page(
        f'<div class="cell_output"><pre>{"a wide printout " * 20}</pre></div>'
        + narrow.format("SpaceInvadersSpaceInvaders") +
        f'<img src="{big}" style="max-width:100%"><img src="{small}"><img src="{small}">'))
    # the same figure fails where the page's smallest text is larger than its 12.5 px
    (book / "large_text.html").write_text(page(f'<pre style="font-size:16px">only 16 px text</pre><img src="{small}">'))
    assert check_book.main([str(tmp_path), "--chromium", CHROMIUM, "--settle", "0.2"]) == 1
    err = capsys.readouterr().err
    bad = [line for line in err.splitlines() if "bad.html" in line]
    assert any("wider than its column" in line and "a wide printout" in line for line in bad), err
    assert any('1 word(s) of a table broken across two lines: "SpaceInvadersSpaceInvaders"' in line
               for line in bad), err
    assert any("figure text shown at" in line for line in bad), err
    assert any("the same figure twice" in line for line in bad), err
    assert any("large_text.html" in line and "smaller than the page's 16 px" in line for line in err.splitlines())
    assert not any("good.html" in line for line in err.splitlines() if line.startswith("  ")), err
    # --allow-wide turns the wide block into a note; the figures still fail
    (book / "bad.html").write_text(page(f'<div class="cell_output"><pre>{"a wide printout " * 20}</pre></div>'))
    (book / "large_text.html").unlink()
    assert check_book.main([str(tmp_path), "--chromium", CHROMIUM, "--settle", "0.2", "--allow-wide"]) == 0
    assert "note: book/bad.html: wider than its column" in capsys.readouterr().err


@pytest.mark.skipif(CHROMIUM is None, reason="needs chromium (apt-get install -y chromium)")
def test_check_book_fails_on_a_table_out_of_its_column_long_code_and_a_long_printout(tmp_path, capsys):
    """A table that does not scroll but sticks out of the text column (book/notation.md's first table was
    727 px in a 688 px column, and the check compared the table with itself), a code cell of 41 lines
    shown unfolded, and a printout of 16 lines; a folded cell of the same length passes."""
    check_book = load_check_book()
    (tmp_path / "index.html").write_text(page("home"))
    book = tmp_path / "book"
    book.mkdir()
    wide_table = '<div><table><tr><td style="white-space: nowrap">{}</td></tr></table></div>'.format("word " * 40)
    code = "\n".join(f"x{i} = {i}" for i in range(41))
    printout = "\n".join(f"line {i}" for i in range(16))
    (book / "bad.html").write_text(page(
        wide_table + f'<div class="cell_input"><pre>{code}</pre></div>'
        f'<div class="cell_output"><div class="output stream"><pre>{printout}</pre></div></div>'
        '<div class="cell_input"><pre># NBVAL_IGNORE_OUTPUT\nx = 1</pre></div>'))
    (book / "good.html").write_text(page(
        f'<details class="hide"><summary>show code</summary><div class="cell_input"><pre>{code}</pre></div></details>'
        f'<div class="cell_output"><div class="output stream"><pre>{printout[:printout.rindex(chr(10))]}</pre></div></div>'))
    assert check_book.main([str(tmp_path), "--chromium", CHROMIUM, "--settle", "0.2"]) == 1
    captured = capsys.readouterr()
    err = captured.err
    bad = [line for line in err.splitlines() if "bad.html" in line]
    assert any("wider than its column" in line and "px column" in line and "word word" in line for line in bad), err
    assert any("a code cell shown with more than 40 lines" in line and "41 lines" in line for line in bad), err
    assert any("a printout of more than 15 lines" in line and "16 lines" in line for line in bad), err
    assert any("a test harness's comment (NBVAL_...) shown" in line for line in bad), err
    assert not any("good.html" in line for line in err.splitlines() if line.startswith("  ")), err
    # each page's length and the code a reader sees, measured (folded code not counted)
    lines = {name: next(line for line in captured.out.splitlines() if name in line) for name in ("bad", "good")}
    assert "43 code lines shown" in lines["bad"] and "0 code lines shown" in lines["good"], captured.out
    assert "1 tables (1 rows)" in lines["bad"] and " screens" in lines["good"], captured.out


@pytest.mark.skipif(CHROMIUM is None, reason="needs chromium (apt-get install -y chromium)")
def test_the_screenshot_shows_a_sticky_header_once_at_the_top(tmp_path):
    """The stitched screenshot of a long page: a sticky header (as the theme's) is drawn in every viewport
    tile, so stitching pasted it over the content mid-page; it must be put in the flow first."""
    from PIL import Image
    from playwright.sync_api import sync_playwright

    check_book = load_check_book()
    body = ('<header style="position: sticky; top: 0; height: 60px; background: rgb(255, 0, 0)">header</header>'
            '<aside style="position: fixed; right: 0; top: 100px; width: 40px; height: 40px; '
            'background: rgb(0, 0, 255)"></aside>' + "<p>text</p>" * 600)
    (tmp_path / "long.html").write_text(f"<!doctype html><html><body style='margin:0'>{body}</body></html>")
    shot = tmp_path / "shot.png"
    server, port = check_book.serve(tmp_path)
    try:
        with sync_playwright() as playwright:
            browser = playwright.chromium.launch(executable_path=CHROMIUM, args=check_book.CHROMIUM_ARGS)
            view = browser.new_page(viewport=check_book.VIEWPORT)
            view.goto(f"http://127.0.0.1:{port}/long.html")
            height = view.evaluate("() => document.documentElement.scrollHeight")
            assert height > 3 * 4000 // 2  # several tiles of 2000 px
            check_book.save_screenshot(view, shot, tile=2000)
            browser.close()
    finally:
        server.shutdown()
    picture = Image.open(shot).convert("RGB")
    red_rows = [y for y in range(0, picture.height, 5) if picture.getpixel((10, y)) == (255, 0, 0)]
    assert red_rows and max(red_rows) < 60, f"the header is drawn at y = {red_rows[-3:]} too"
    blue = [y for y in range(0, picture.height, 5) if picture.getpixel((1260, y)) == (0, 0, 255)]
    assert not blue, f"the fixed box is drawn at y = {blue[:3]}"


def test_a_chapter_longer_than_its_screens_or_showing_too_much_code_fails_and_a_report_page_does_not():
    check_book = load_check_book()
    long = {"screens": check_book.MAX_SCREENS + 0.5, "codeShown": check_book.MAX_SHOWN_CODE + 1}
    short = {"screens": check_book.MAX_SCREENS - 0.5, "codeShown": check_book.MAX_SHOWN_CODE}
    problems = check_book.chapter_problems("notebooks/06_findings.html", long)
    assert len(problems) == 2 and "screens" in problems[0] and "lines of code shown" in problems[1]
    assert check_book.chapter_problems("notebooks/06_findings.html", short) == []
    assert check_book.chapter_problems("notebooks/report_training.html", long) == []  # the report is long
    assert check_book.chapter_problems("book/api/runs.html", long) == []
