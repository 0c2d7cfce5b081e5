"""The README's Python code blocks run as written."""
import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def python_blocks():
    return re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


def test_readme_has_a_tour():
    blocks = python_blocks()
    assert blocks and len(blocks[0].strip().splitlines()) <= 12


def test_readme_blocks_run(capsys):
    for block in python_blocks():
        exec(compile(block, str(README), "exec"), {"__name__": "__readme__"})
    out = capsys.readouterr().out
    assert "audit passed" in out and "(17,)" in out
