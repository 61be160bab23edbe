"""No import circle anywhere in the package: no two modules import each other, straight or round a loop, inside a
folder as between folders, imports inside functions and under ``TYPE_CHECKING`` counted (grimp sees them all). The
layers contract (pyproject.toml, ``lint-imports``) cannot see a circle inside one layer; this test does."""

from __future__ import annotations

import os
import sys

import grimp
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "scripts"))
from house import circles, ties  # noqa: E402

sys.path.pop(0)

# Circles that a change in progress leaves open, each until its part lands (then this test says to strike it): none.
WAITING: set[frozenset[str]] = set()


def check_no_circles(graph: grimp.ImportGraph, waiting: set[frozenset[str]] = frozenset()) -> None:
    """Fail naming every circle of ``graph`` but those ``waiting``, with the imports that tie each, and every circle
    of ``waiting`` that has gone (to strike from the list)."""
    found = circles(graph)
    new = [c for c in found if frozenset(c) not in waiting]
    gone = [sorted(c) for c in waiting if c not in {frozenset(c) for c in found}]
    message = [f"import circle of {len(c)} modules: " + "; ".join(ties(graph, c)) for c in new]
    message += [f"the circle {c} has gone: strike it from WAITING" for c in gone]
    assert not message, "\n".join(message)


def test_the_package_has_no_import_circle():
    check_no_circles(grimp.build_graph("sb3_offline", cache_dir=None), WAITING)


def _package(root, files: dict[str, str]) -> None:
    for name, text in files.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)


def test_a_planted_circle_is_named_with_its_imports(tmp_path, monkeypatch):
    # a.py imports b.py inside a function, b.py imports a.py at the top, c.py imports both and is in no circle
    _package(tmp_path, {"planted/__init__.py": "", "planted/a.py": "def f():\n    from planted import b\n",
                        "planted/b.py": "from planted.a import f\n", "planted/c.py": "from planted import a, b\n",
                        "planted/inner/__init__.py": "", "planted/inner/d.py": "from planted.inner import e\n",
                        "planted/inner/e.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
                                              "    from planted.inner import d\n"})  # fmt: skip
    monkeypatch.syspath_prepend(str(tmp_path))
    graph = grimp.build_graph("planted", cache_dir=None)
    assert circles(graph) == [["planted.a", "planted.b"], ["planted.inner.d", "planted.inner.e"]]
    with pytest.raises(AssertionError) as failed:
        check_no_circles(graph)
    text = str(failed.value)
    assert "planted.a:2 -> planted.b; planted.b:1 -> planted.a" in text
    assert "planted.inner.d:1 -> planted.inner.e; planted.inner.e:3 -> planted.inner.d" in text
    check_no_circles(graph, {frozenset({"planted.a", "planted.b"}), frozenset({"planted.inner.d", "planted.inner.e"})})
    with pytest.raises(AssertionError, match=r"the circle \['planted.x', 'planted.y'\] has gone"):
        check_no_circles(graph, {frozenset({"planted.a", "planted.b"}), frozenset({"planted.inner.d", "planted.inner.e"}),
                                 frozenset({"planted.x", "planted.y"})})  # fmt: skip
