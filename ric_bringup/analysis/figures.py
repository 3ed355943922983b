"""matplotlib, headless: every figure of the project is drawn without a display."""

from __future__ import annotations

from pathlib import Path

DPI = 110


def headless():
    """pyplot on the Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save(fig, path: Path) -> Path:
    """Lay out, write (PNG at DPI) and close ``fig``; the path."""
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    headless().close(fig)
    return path
