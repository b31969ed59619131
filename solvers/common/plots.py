"""Figures of the solvers' PNG plots: matplotlib on its file-only backend, imported when first drawn."""
from pathlib import Path


def subplots(*args, **kwargs):
    """matplotlib.pyplot.subplots on the Agg backend (runs have no display)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt.subplots(*args, **kwargs)


def save(fig, path: Path, dpi: int = 110) -> None:
    """Lay out, write and release the figure."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
