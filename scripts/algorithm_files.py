"""Which files of the repository name an algorithm, by what they are: its folder, yml, own tests and docs page, the
package's export line, and anything else. An algorithm added through its declaration shows only the first five
(and in the package's code, one line outside its folder: the export; comments and docstrings are not counted).

    python scripts/algorithm_files.py td3_bc bc        # prints JSON, one object per algorithm
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import tokenize

from sb3_offline.registry import declaration

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def code_mentions(path: str, name: str, class_name: str) -> list[tuple[int, str]]:
    """The lines of a Python file whose code (not its comments or docstrings) names the class or the quoted name."""
    with open(path, "rb") as f:
        tokens = list(tokenize.tokenize(f.readline))
    with open(path) as f:
        lines = f.read().splitlines()
    rows = set()
    for token in tokens:
        if token.type == tokenize.NAME and token.string == class_name:
            rows.add(token.start[0])
        elif token.type == tokenize.STRING and token.string.strip("'\"") == name:
            rows.add(token.start[0])
    return [(row, lines[row - 1].strip()) for row in sorted(rows)]


def mentions(name: str) -> dict:
    a = declaration(name)
    cls = a.load()
    folder = ".".join((a.cls.partition(":")[0] if isinstance(a.cls, str) else cls.__module__).split(".")[:2])
    folder = folder.replace(".", "/") + "/"
    pattern = rf"\b({re.escape(name)}|{re.escape(cls.__name__)})\b"
    files = subprocess.run(["git", "grep", "-l", "-I", "-P", pattern], cwd=ROOT, capture_output=True, text=True).stdout.split()
    own = {f"sb3_offline/hyperparams/{a.yml_name}": "yml", f"tests/test_{name}.py": "tests",
           f"docs/modules/{name}.md": "docs page"}  # fmt: skip
    kinds: dict[str, list[str]] = {}
    package_lines: list[str] = []
    for path in files:
        if path.startswith(folder):
            kind = "folder"
        elif path in own:
            kind = own[path]
        elif path == "sb3_offline/__init__.py":
            kind = "export"
        elif path.startswith("results/") or path == "docs/results.md":
            kind = "results"
        else:
            kind = "other " + path.split("/")[0]
        kinds.setdefault(kind, []).append(path)
    sources = subprocess.run(["git", "ls-files", "sb3_offline/*.py"], cwd=ROOT, capture_output=True, text=True).stdout
    for path in sources.split():
        if not path.startswith(folder):
            found = code_mentions(os.path.join(ROOT, path), name, cls.__name__)
            package_lines += [f"{path}:{row}: {line}" for row, line in found]
    return {"algorithm": name, "class": cls.__name__, "folder": folder, "files": kinds,
            "package_lines_outside_folder": package_lines}  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("algorithms", nargs="+")
    for name in parser.parse_args().algorithms:
        print(json.dumps(mentions(name), indent=2))


if __name__ == "__main__":
    main()
