"""The API pages read as written: no ``#:`` comment of a module or class attribute loses its first words
to Napoleon, which takes the text before the first colon of an attribute's docstring for its type."""
import ast
import inspect
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def doc_comments():
    """``(file:line, text)`` of every attribute docstring in the library: each ``#:`` comment block, and
    each string right after an assignment in a module or class body."""
    found = []
    for path in sorted((ROOT / "minirt").rglob("*.py")):
        tree = ast.parse(path.read_text())
        for scope in [tree, *(n for n in ast.walk(tree) if isinstance(n, ast.ClassDef))]:
            for before, node in zip(scope.body, scope.body[1:]):
                if (isinstance(before, (ast.Assign, ast.AnnAssign)) and isinstance(node, ast.Expr)
                        and isinstance(node.value, ast.Constant) and isinstance(node.value.value, str)):
                    found.append((f"{path.relative_to(ROOT)}:{node.lineno}", inspect.cleandoc(node.value.value)))
        block, start = [], None
        for number, line in enumerate(path.read_text().splitlines(), 1):
            stripped = line.strip()
            if stripped.startswith("#:"):
                if not block:
                    start = number
                block.append(stripped[2:].strip())
            elif block:
                found.append((f"{path.relative_to(ROOT)}:{start}", "\n".join(block)))
                block = []
    return found


def test_there_are_doc_comments_to_check():
    assert len(doc_comments()) >= 10


@pytest.mark.parametrize("where, text", doc_comments(), ids=[w for w, _ in doc_comments()])
def test_a_doc_comment_is_not_split_into_a_type(where, text):
    from sphinx.ext.napoleon import Config
    from sphinx.ext.napoleon.docstring import GoogleDocstring

    rendered = str(GoogleDocstring(text, Config(napoleon_numpy_docstring=False), what="attribute", name="X"))
    assert ":type:" not in rendered, f"{where}: Napoleon reads the text before the first colon as a type: {text[:80]!r}"
