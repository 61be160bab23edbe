"""What every figure of a run folder shares (:mod:`~sb3_offline.experiments.plots`'s and the selection's,
:mod:`~sb3_offline.experiments.select`): matplotlib without a display, a PNG written and closed, its numbers as CSV."""

from __future__ import annotations

import csv
import os
from typing import Any


def pyplot():
    """``matplotlib.pyplot`` on the Agg backend (no display needed)."""
    try:  # matplotlib is an extra (plot, experiments): imported only when a figure is drawn
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as e:  # pragma: no cover - exercised only without the extra
        raise ImportError("plots need matplotlib: pip install 'sb3-offline[experiments]'") from e
    return plt


def save(fig, plt, out_dir: str, name: str, metadata: dict[str, str] | None = None, whole: bool = False) -> list[str]:
    """``fig`` as ``out_dir/<name>.png`` (120 dpi, ``metadata`` in its text chunks), then closed; returns its path.
    ``whole``: cropped to all it draws, for figures whose labels lie outside the figure (rliable's)."""
    path = os.path.join(out_dir, f"{name}.png")
    if not whole:
        fig.tight_layout()
    fig.savefig(path, dpi=120, metadata=metadata, bbox_inches="tight" if whole else None)
    plt.close(fig)
    return [path]


def write_csv(path: str, header: list[str], rows: list[list[Any]]) -> None:
    """A figure's numbers beside it: ``header`` then ``rows``."""
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(header)
        writer.writerows(rows)
