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
