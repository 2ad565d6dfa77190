"""How ``vtol-paper`` writes a figure: laid out, 110 dpi, closed (matplotlib keeps open figures alive)."""

from __future__ import annotations

from pathlib import Path


def save_figure(fig, out: Path, name: str) -> str:
    """Lay ``fig`` out, write it to ``out/name`` and close it; returns ``name``."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(out / name, dpi=110)
    plt.close(fig)
    return name
