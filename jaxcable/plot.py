"""Matplotlib figures (the only module that imports matplotlib).  Each function writes one PNG."""

from __future__ import annotations

import os
import tempfile

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["save_figure", "plot_mode_shapes"]


def save_figure(fig, path: str) -> None:
    """Write ``fig`` to ``path`` atomically (a temporary file in the same folder, then rename)."""
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(dir=folder, suffix=".png.part")
    os.close(fd)
    try:
        fig.savefig(tmp, format="png", dpi=120)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise
    finally:
        plt.close(fig)


def plot_mode_shapes(results: list[dict], path: str) -> None:
    """Transverse mode shapes, one panel per tension.

    ``results``: dicts with ``tension_n``, ``x_m`` ``(n,)``, ``shapes`` ``(count, n)``, ``frequency_hz``
    ``(count,)`` and ``kind`` ``(count,)`` (strings).
    """
    fig, axes = plt.subplots(len(results), 1, figsize=(7, 2.4 * len(results) + 0.6), squeeze=False)
    for ax, res in zip(axes[:, 0], results, strict=True):
        x = np.asarray(res["x_m"])
        for shape, freq, kind in zip(res["shapes"], res["frequency_hz"], res["kind"], strict=True):
            ax.plot(x, shape, marker=".", ms=3, label=f"{freq:.2f} Hz ({kind})")
        ax.axhline(0.0, color="0.6", lw=0.5)
        ax.set_title(f"T = {res['tension_n']:g} N")
        ax.set_ylabel("normal displacement [-]")
        ax.legend(fontsize=7, ncol=3, loc="upper right")
    axes[-1, 0].set_xlabel("x along span [m]")
    fig.tight_layout()
    save_figure(fig, path)
