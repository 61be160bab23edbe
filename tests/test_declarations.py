"""One declaration per algorithm (sb3_offline.common.declaration): the registry, the CLI, RL Zoo, the study's
settings, the docs and the layers all follow from the declarations, and a folder that declares nothing is refused."""

from __future__ import annotations

import gc
import importlib
import os
import sys

import grimp
import pytest

import sb3_offline
from sb3_offline.common.declaration import Algorithm
from sb3_offline.registry import DECLARATIONS, NOT_ALGORITHMS, _declarations, algo_class, names

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ABOVE = ["sb3_offline.cli", "sb3_offline.zoo", "sb3_offline.experiments", "sb3_offline.run", "sb3_offline.registry"]
BELOW = ["sb3_offline.ope", "sb3_offline.common", "sb3_offline.datasets", "sb3_offline.envs", "sb3_offline.hyperparams",
         "sb3_offline.files"]  # fmt: skip


def _folder(a: Algorithm) -> str:
    module = a.cls.partition(":")[0] if isinstance(a.cls, str) else a.cls.__module__
    return ".".join(module.split(".")[:2])


FOLDERS = sorted({_folder(a) for a in DECLARATIONS.values()})


def test_every_declaration_names_its_class_file_and_page():
    folder = os.path.join(ROOT, "docs", "modules")
    pages = "".join(open(os.path.join(folder, f)).read() for f in os.listdir(folder) if f.endswith(".md"))
    for name, a in DECLARATIONS.items():
        cls = a.load()
        assert algo_class(name) is cls
        assert os.path.isfile(os.path.join(ROOT, "sb3_offline", "hyperparams", a.yml_name)), a.yml_name
        assert cls.__name__ in pages, f"no page in docs/modules names {cls.__name__}"
        assert (cls.__doc__ or "").strip(), f"{cls.__name__} has no docstring"
        assert hasattr(sb3_offline, cls.__name__) or a.extra, f"{cls.__name__} is not exported by sb3_offline"


def test_flags_select_the_algorithms():
    assert set(names(discrete=True)) == {n for n, a in DECLARATIONS.items() if a.discrete}
    assert "iql" in names(offline=True, online=True, box=True)
    assert set(names(discrete=True)) & set(names(box=True)) == {"bc"}  # BC takes both
    assert "bc" not in names(online=True)


def test_the_algorithm_folders_import_nothing_above_them_and_nothing_below_imports_them():
    graph = grimp.build_graph("sb3_offline")
    for folder in FOLDERS:
        for up in ABOVE:
            assert not graph.chain_exists(importer=folder, imported=up, as_packages=True), f"{folder} imports {up}"
        for low in BELOW:
            assert not graph.chain_exists(importer=low, imported=folder, as_packages=True), f"{low} imports {folder}"
        for other in FOLDERS:
            if other != folder and graph.chain_exists(importer=folder, imported=other, as_packages=True):
                assert not graph.chain_exists(importer=other, imported=folder, as_packages=True), f"{folder} <-> {other}"


def test_a_folder_without_a_declaration_is_refused(tmp_path, monkeypatch):
    package = tmp_path / "newalgo"
    package.mkdir()
    (package / "__init__.py").write_text("class NewAlgo:\n    pass\n")
    monkeypatch.setattr(sb3_offline, "__path__", [*sb3_offline.__path__, str(tmp_path)])
    with pytest.raises(ImportError, match="newalgo/__init__.py declares no ALGORITHMS"):
        _declarations()
    sys.modules.pop("sb3_offline.newalgo", None)


def test_a_new_folder_is_found_with_no_other_edit(tmp_path, monkeypatch):
    package = tmp_path / "newalgo"
    package.mkdir()
    (package / "__init__.py").write_text(
        "from sb3_offline.common.declaration import Algorithm\nfrom sb3_offline.iql import IQL\n\n"
        "class NewAlgo(IQL):\n    '''IQL under another name.'''\n\n"
        "ALGORITHMS = (Algorithm('newalgo', NewAlgo, study={'beta': 1.0}),)\n"
    )
    monkeypatch.setattr(sb3_offline, "__path__", [*sb3_offline.__path__, str(tmp_path)])
    try:
        found = _declarations()
        assert "newalgo" in found and found["newalgo"].load().__name__ == "NewAlgo"
        assert list(found)[: len(DECLARATIONS)] != [] and set(DECLARATIONS) < set(found)
    finally:
        sys.modules.pop("sb3_offline.newalgo", None)
        vars(sb3_offline).pop("newalgo", None)  # (an import sets the submodule on its package too)
        found = None
        gc.collect()  # NewAlgo goes: a subclass that lived on would be one more class that loads IQL's zips


def test_bad_declarations_are_refused():
    with pytest.raises(ValueError, match="lower-case"):
        Algorithm("IQL", object)
    with pytest.raises(ValueError, match="neither offline nor online"):
        Algorithm("x", object, offline=False, online=False)
    with pytest.raises(ImportError, match=r'needs no_such_module: pip install "sb3-offline\[nope\]"'):
        Algorithm("x", "no_such_module:X", extra="nope").load()


def test_the_not_algorithms_are_folders():
    for name in NOT_ALGORITHMS:
        assert importlib.util.find_spec(f"sb3_offline.{name}") is not None, name


# The seed study's own modules name the algorithms it compared (its published numbers, its protocol's SAC as SAC-N):
# data about the study, not lists of algorithms.
STUDY_CODE = ("sb3_offline/experiments/", "sb3_offline/cli.py")


@pytest.mark.parametrize("name", list(DECLARATIONS))
def test_the_package_names_an_algorithm_only_in_its_folder_and_its_export_line(name):
    sys.path.insert(0, os.path.join(ROOT, "scripts"))
    try:
        from algorithm_files import mentions
    finally:
        sys.path.pop(0)
    # (another algorithm may build on it, as ReBRAC on TD3BC: that is no list of algorithms)
    others = tuple(folder.replace(".", "/") + "/" for folder in FOLDERS)
    lines = [line for line in mentions(name)["package_lines_outside_folder"] if not line.startswith(STUDY_CODE + others)]
    assert len(lines) <= 1 and all(line.startswith("sb3_offline/__init__.py:") for line in lines), lines


@pytest.mark.parametrize("name", list(DECLARATIONS))
def test_every_algorithm_takes_real_keyword_arguments(name):
    """SB3's convention: help(), IDEs and the API docs show every argument with its default (no *args / **kwargs)."""
    import inspect

    parameters = inspect.signature(DECLARATIONS[name].load()).parameters.values()
    hidden = [p.name for p in parameters if p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]
    assert not hidden, f"{name} hides its arguments behind {hidden}"
