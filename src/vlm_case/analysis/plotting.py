"""matplotlib for every figure of the package: headless (Agg), each figure saved the same way.

Every plot (a stored run's, the paper's figures, the studies') draws through :func:`pyplot`
and saves through :func:`save_figure`; figures are built from stored results only, never by
simulating.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any


def pyplot() -> Any:
    """matplotlib's pyplot on the Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(figure: Any, directory: Path, name: str) -> list[Path]:
    """Write ``name``.png (150 dpi) and .pdf into ``directory`` and close the figure."""
    paths = [directory / f"{name}.png", directory / f"{name}.pdf"]
    figure.savefig(paths[0], dpi=150)
    figure.savefig(paths[1])
    pyplot().close(figure)
    return paths
