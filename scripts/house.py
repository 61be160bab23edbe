"""The package's house in figures, measured from its code: the import circles (strongly connected components of the
module import graph, imports inside functions included), the lines of each folder, and the imports made inside
functions (all of them, and those of the package's own modules).

    python scripts/house.py            # prints JSON
"""

from __future__ import annotations

import argparse
import ast
import json
import os
from collections import Counter

import grimp

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PACKAGE = "sb3_offline"


def circles(graph: grimp.ImportGraph) -> list[list[str]]:
    """Every set of two or more modules that import each other in a loop (Tarjan's strongly connected components),
    each sorted, the largest first."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found = []
    for root in sorted(graph.modules):
        if root in index:
            continue
        # An explicit stack of (module, its imports left to visit): the graph may be deeper than Python's recursion.
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        work = [(root, iter(sorted(graph.find_modules_directly_imported_by(root))))]
        while work:
            module, imports = work[-1]
            imported = next(imports, None)
            if imported is not None:
                if imported not in index:
                    index[imported] = low[imported] = len(index)
                    stack.append(imported)
                    on_stack.add(imported)
                    work.append((imported, iter(sorted(graph.find_modules_directly_imported_by(imported)))))
                elif imported in on_stack:
                    low[module] = min(low[module], index[imported])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[module])
            if low[module] == index[module]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == module:
                        break
                if len(component) > 1:
                    found.append(sorted(component))
    return sorted(found, key=lambda c: (-len(c), c))


def ties(graph: grimp.ImportGraph, circle: list[str]) -> list[str]:
    """The imports that hold a circle together, one ``importer:line -> imported`` each."""
    members = set(circle)
    lines = []
    for importer in circle:
        for imported in sorted(graph.find_modules_directly_imported_by(importer) & members):
            for detail in graph.get_import_details(importer=importer, imported=imported):
                lines.append(f"{importer}:{detail['line_number']} -> {imported}")
    return lines


def _files(package_dir: str) -> list[str]:
    paths = []
    for folder, dirs, files in os.walk(package_dir):
        dirs[:] = sorted(d for d in dirs if d != "__pycache__")
        paths += [os.path.join(folder, f) for f in sorted(files) if f.endswith(".py")]
    return paths


def lines_per_folder(package_dir: str) -> dict[str, int]:
    """Lines of Python in each folder of the package (its top-level files under the package's own name)."""
    counts: Counter[str] = Counter()
    for path in _files(package_dir):
        parts = os.path.relpath(path, package_dir).split(os.sep)
        folder = PACKAGE + "/" + (parts[0] + "/" if len(parts) > 1 else "")
        with open(path) as f:
            counts[folder] += sum(1 for _ in f)
    return dict(sorted(counts.items()))


def imports_in_functions(package_dir: str) -> dict:
    """The import statements inside a function (or a method), in all and of the package's own modules, by file."""
    total, own = 0, 0
    by_file: Counter[str] = Counter()
    own_by_file: Counter[str] = Counter()
    for path in _files(package_dir):
        with open(path) as f:
            tree = ast.parse(f.read(), path)
        for function in ast.walk(tree):
            if not isinstance(function, ast.FunctionDef | ast.AsyncFunctionDef):
                continue
            # ast.walk of a function reaches its nested functions too: count each import at its innermost function.
            for node in _own_body(function):
                if isinstance(node, ast.Import):
                    names = [alias.name for alias in node.names]
                elif isinstance(node, ast.ImportFrom):
                    names = ["." if node.level else node.module or ""]
                else:
                    continue
                total += 1
                by_file[os.path.relpath(path, ROOT)] += 1
                if any(name == "." or name.split(".")[0] == PACKAGE for name in names):
                    own += 1
                    own_by_file[os.path.relpath(path, ROOT)] += 1
    return {"total": total, "own": own, "by_file": dict(by_file.most_common()), "own_by_file": dict(own_by_file.most_common())}


def _own_body(function: ast.AST):
    """The nodes of a function that no function nested in it holds."""
    todo = list(ast.iter_child_nodes(function))
    while todo:
        node = todo.pop()
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda):
            continue
        yield node
        todo.extend(ast.iter_child_nodes(node))


def measure(package: str = PACKAGE) -> dict:
    package_dir = os.path.join(ROOT, package)
    graph = grimp.build_graph(package, cache_dir=None)
    found = circles(graph)
    return {
        "modules": len(graph.modules),
        "imports": sum(len(graph.find_modules_directly_imported_by(m)) for m in graph.modules),
        "circles": len(found),
        "circle_members": found,
        "lines_per_folder": lines_per_folder(package_dir),
        "imports_in_functions": imports_in_functions(package_dir),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.parse_args()
    print(json.dumps(measure(), indent=2))


if __name__ == "__main__":
    main()
