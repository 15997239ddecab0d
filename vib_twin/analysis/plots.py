"""Figures (matplotlib, Agg: no display needed), labelled with SI units."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vib_twin.analysis.errors import AnalysisError
from vib_twin.models.linear import FloatArray


def restoring_moment_figure(
    angle_deg: FloatArray, yaw_moment: FloatArray, pitch_moment: FloatArray, path: Path
) -> None:
    """Seed 002 Figs. 5-6: pressure moment about yaw and about pitch against the angle."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if path.suffix.lower() not in (".png", ".svg", ".pdf"):
        raise AnalysisError(f"--plot {path}: the file must end in .png, .svg or .pdf")
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True, constrained_layout=True)
    for ax, moment, what, fig_no in (
        (axes[0], yaw_moment, "yaw angle phi", 5),
        (axes[1], pitch_moment, "pitch angle theta", 6),
    ):
        ax.plot(angle_deg, np.asarray(moment) * 1e-3, "o-", ms=3)
        ax.axhline(0.0, color="0.6", lw=0.8)
        ax.axvline(0.0, color="0.6", lw=0.8)
        ax.set_xlabel(f"{what} (deg)")
        ax.set_title(f"pressure restoring moment (seed 002 Fig. {fig_no})")
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel("moment (kN m)")
    try:
        fig.savefig(path, dpi=120)
    except OSError as exc:
        raise AnalysisError(f"--plot {path}: cannot write the figure: {exc}") from None
    finally:
        plt.close(fig)
