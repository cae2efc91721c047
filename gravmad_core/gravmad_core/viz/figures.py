"""Headless matplotlib figures written atomically as PNG."""

from __future__ import annotations

import io
import os
from typing import Any

import matplotlib

matplotlib.use("Agg")  # no display: the core runs headless
import matplotlib.pyplot as plt  # noqa: E402

from ..fileio import atomic_write_bytes  # noqa: E402


def new_figure(rows: int, cols: int, **kwargs: Any) -> tuple[plt.Figure, Any]:
    """A figure with a grid of axes (plt.subplots arguments)."""
    return plt.subplots(rows, cols, dpi=110, **kwargs)


def empty_figure(**kwargs: Any) -> plt.Figure:
    """A figure to add axes to (plt.figure arguments), e.g. 3D ones."""
    return plt.figure(dpi=110, **kwargs)


def save_png(fig: plt.Figure, out: str | os.PathLike) -> None:
    """Write the figure to `out` (atomically) and close it."""
    buf = io.BytesIO()
    fig.tight_layout()
    fig.savefig(buf, format="png")
    plt.close(fig)
    atomic_write_bytes(out, buf.getvalue())
