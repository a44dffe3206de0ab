"""The paper's Figures 5 and 7: segment angles over the gait cycle with their fitted sinusoids.

Figure 5 shows the left and right hip (thigh) angles, Figure 7 the forearm angles; each panel draws every
cycle's measured angle (thin) and its fit ``A sin(2π t/T + φ) + c`` (dashed) against the share of the
cycle from the reference foot's toe-off, and the walk's mean fit (bold) whose numbers enter the descriptor.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from motion.motion import Motion

from .descriptor import CycleLike, fit_sinusoids, mean_fit, sample_cycles, sinusoid

FIGURES = {"figure5": ("left_hip", "right_hip"), "figure7": ("left_forearm", "right_forearm")}
_TITLES = {"left_hip": "left hip (thigh)", "right_hip": "right hip (thigh)",
           "left_forearm": "left forearm", "right_forearm": "right forearm"}


def plot_angle_fits(motion: Motion, path: str | os.PathLike, angles: Sequence[str], *,
                    cycles: Sequence[CycleLike] | None = None, foot: str = "left", title: str = "") -> Path:
    """Write a PNG with one panel per angle: measured cycles, per-cycle fits and the mean fit (degrees)."""
    samples = sample_cycles(motion, cycles=cycles, foot=foot)
    percent = samples.phase * 100
    figure = Figure(figsize=(4.2 * len(angles), 3.4), dpi=120, layout="constrained")
    FigureCanvasAgg(figure)
    for k, angle in enumerate(angles):
        ax = figure.add_subplot(1, len(angles), k + 1)
        series = samples.angles[angle]
        fits = fit_sinusoids(series, samples.phase)
        for measured, fitted in zip(series, sinusoid(fits, samples.phase), strict=True):
            line, = ax.plot(percent, np.degrees(measured), lw=0.8, alpha=0.6)
            ax.plot(percent, np.degrees(fitted), ls="--", lw=0.8, color=line.get_color())
        mean = mean_fit(fits)
        ax.plot(percent, np.degrees(sinusoid(mean, samples.phase)[0]), color="black", lw=2.2,
                label=f"A={np.degrees(mean[0]):.1f}°, φ={mean[1]:.2f} rad, c={np.degrees(mean[2]):.1f}°")
        ax.set_title(_TITLES.get(angle, angle))
        ax.set_xlabel(f"% of gait cycle ({foot} toe-off = 0)")
        ax.set_ylabel("angle to forward direction (°)")
        ax.legend(loc="lower left", fontsize=7)
    figure.suptitle(title or f"{Path(motion.source or 'motion').name}: {len(series)} cycles")
    path = Path(path)
    figure.savefig(path, format="png")
    return path


def plot_paper_figures(motion: Motion, folder: str | os.PathLike, stem: str, *,
                       cycles: Sequence[CycleLike] | None = None, foot: str = "left") -> list[Path]:
    """Figures 5 (hips) and 7 (forearms) of one walk as ``STEM_figure5.png`` and ``STEM_figure7.png``."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    return [plot_angle_fits(motion, folder / f"{stem}_{name}.png", angles, cycles=cycles, foot=foot,
                            title=f"{stem}: {name.replace('figure', 'Figure ')} — {' and '.join(angles)}")
            for name, angles in FIGURES.items()]
