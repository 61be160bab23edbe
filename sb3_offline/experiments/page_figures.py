"""The results page's images: a run folder's figures drawn (``sb3-offline plot``), copied into the page's figures
folder and linked from its section, in the page's order; the images there that the page no longer shows removed."""

from __future__ import annotations

import os
import re
import shutil
from typing import Any

from sb3_offline.experiments.plots import grid_name, grid_source, plot_run, png_source
from sb3_offline.experiments.select import plot_selection


def link(prefix: str, name: str, target: str, page_dir: str, shown: set[str] | None) -> list[str]:
    """The page's line for the image ``target`` (a path with ``/`` on every system), noted in ``shown``."""
    if shown is not None:
        shown.add(os.path.normcase(os.path.abspath(target)))
    return [f"![{prefix}: {name[:-4]}]({os.path.relpath(target, page_dir).replace(os.sep, '/')})", ""]


def section_figures(folder: str, figures_dir: str, page_dir: str, results: dict[str, Any], regret: bool = False,
             shown: set[str] | None = None, aggregates: dict[str, Any] | None = None) -> list[str]:  # fmt: skip
    """Draw the run folder's plots (``sb3-offline plot``; ``aggregates``: rliable's, when the page has them already)
    and copy its curves, rliable's figures and Pendulum grids (and with ``regret`` its regret bars) beside the page.
    A Pendulum grid needs its cell's model, which the results store leaves out: one that cannot be drawn here and was
    drawn before from the entry's current first cell stays (the PNG records its source,
    :func:`~sb3_offline.experiments.plots.grid_source`; one drawn before sources were recorded stays too)."""
    os.makedirs(figures_dir, exist_ok=True)
    lines = []
    prefix = os.path.basename(os.path.normpath(folder))
    drawn = {os.path.basename(p): p for p in plot_run(folder, results, aggregates)}
    kept = []
    for entry in results.values():
        name = f"{grid_name(entry)}.png"
        existing = os.path.join(figures_dir, f"{prefix}-{name}")
        if name not in drawn and os.path.isfile(existing) and png_source(existing) in (None, grid_source(folder, entry)):
            kept.append(name)
    for name in in_figure_order([*drawn, *kept], results):
        if name.endswith(".png") and name.startswith(("curves-", *RLIABLE_KINDS, "grid-", *(("regret-",) if regret else ()))):
            target = os.path.join(figures_dir, f"{prefix}-{name}")
            if name in drawn:
                shutil.copyfile(drawn[name], target)
            lines += link(prefix, name, target, page_dir, shown)
    return lines


RLIABLE_KINDS = ("aggregate-", "profile-", "improvement-")  # (sb3_offline.experiments.aggregates)
_FIGURE_ORDER = ("curves-", "regret-", *RLIABLE_KINDS, "grid-")


def in_figure_order(names: list[str], results: dict[str, Any]) -> list[str]:
    """A section's images in the page's order: the curves, the regret bars, rliable's aggregates, performance
    profiles and probabilities of improvement, then the Pendulum grids in the table's
    order (those drawn here and those kept from before alike); others last, each kind as it came."""
    row = {f"{grid_name(entry)}.png": i for i, entry in enumerate(results.values())}

    def rank(name: str) -> tuple[int, int]:
        kind = next((i for i, k in enumerate(_FIGURE_ORDER) if name.startswith(k)), len(_FIGURE_ORDER))
        return kind, row.get(name, -1)

    return sorted(names, key=rank)


# a run folder's images: <folder>-<kind>-<entry>.png
_FIGURE_KINDS = "(?:curves|grid|regret|budget|select|aggregate|profile|improvement)"


def remove_unshown(figures_dir: str, shown: set[str], prefixes: list[str], whole: bool) -> list[str]:
    """Remove the PNG images in the page's figures folder that the page does not show (``shown``: their absolute
    paths): those of the run folders named by ``prefixes`` (a run folder's images are named after it), and with
    ``whole`` (the page is of whole stores) every other one too (a run folder that went). Returns their names."""
    removed = []
    for name in sorted(os.listdir(figures_dir)) if os.path.isdir(figures_dir) else []:
        path = os.path.join(figures_dir, name)
        owned = any(re.match(rf"{re.escape(prefix)}-{_FIGURE_KINDS}-", name) for prefix in prefixes)
        if name.endswith(".png") and (owned or whole) and os.path.normcase(os.path.abspath(path)) not in shown:
            os.remove(path)
            removed.append(name)
    return removed


def selection_figures(folder: str, results: dict[str, Any], figures_dir: str, page_dir: str,
                      shown: set[str] | None = None) -> list[str]:  # fmt: skip
    """Draw a select run folder's figures (:func:`~sb3_offline.experiments.select.plot_selection`) and copy them
    beside the page; returns the page's lines that show them."""
    os.makedirs(figures_dir, exist_ok=True)
    lines = []
    prefix = os.path.basename(os.path.normpath(folder))
    for path in plot_selection(folder, results):
        name = os.path.basename(path)
        if name.endswith(".png"):
            target = os.path.join(figures_dir, f"{prefix}-{name}")
            shutil.copyfile(path, target)
            lines += link(prefix, name, target, page_dir, shown)
    return lines
