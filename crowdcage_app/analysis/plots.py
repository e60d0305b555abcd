"""PNG plots of measurements: density, speed and N-t over time, the fundamental diagram.

Figures are drawn on matplotlib's Agg canvas directly (``FigureCanvasAgg``), never
through ``pyplot``, so no GUI backend is chosen or loaded, not even inside the
editor's process.  Several measurements (an edit's before and after) are overlaid,
one colour each, with a legend.
"""

from __future__ import annotations

import io
from collections.abc import Callable, Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .measure import Measurement

Labelled = Sequence[tuple[str, Measurement]]


def _density(axes: Axes, m: Measurement, label: str, colour: str) -> None:
    axes.plot(m.time, m.classic_density, color=colour, lw=1, label=f"{label} classic")
    if m.voronoi_step:
        known = np.isfinite(m.voronoi_density)  # every voronoi_step-th frame
        axes.plot(m.time[known], m.voronoi_density[known], color=colour, lw=1, ls="--",
                  label=f"{label} Voronoi")
    axes.set(title="Density in the measurement area", xlabel="time [s]",
             ylabel="density [1/m²]")


def _speed(axes: Axes, m: Measurement, label: str, colour: str) -> None:
    axes.plot(m.time, m.mean_speed, color=colour, lw=1, label=label)
    axes.set(title="Mean speed in the measurement area", xlabel="time [s]",
             ylabel="speed [m/s]")


def _nt(axes: Axes, m: Measurement, label: str, colour: str) -> None:
    axes.step(m.time, m.nt, where="post", color=colour, lw=1, label=label)
    axes.set(title="N-t: pedestrians that crossed the line", xlabel="time [s]",
             ylabel="pedestrians")


def _fundamental(axes: Axes, m: Measurement, label: str, colour: str) -> None:
    _, density, speed = m.fundamental_diagram()
    axes.scatter(density, speed, s=6, alpha=0.5, color=colour,
                 label=f"{label} ({m.density_method} density)")
    axes.set(title="Fundamental diagram (one point per frame)",
             xlabel="density [1/m²]", ylabel="speed [m/s]")


#: File name and drawing function of each plot.
PLOTS: dict[str, Callable[[Axes, Measurement, str, str], None]] = {
    "density_time.png": _density, "speed_time.png": _speed, "nt.png": _nt,
    "fundamental_diagram.png": _fundamental,
}


def render_plots(measurements: Labelled) -> dict[str, bytes]:
    """The PNG bytes of every plot in :data:`PLOTS`, keyed by file name.

    Parameters
    ----------
    measurements : sequence of (label, Measurement)
        Drawn in order, the label in the legend.
    """
    return {name: _png(draw, measurements) for name, draw in PLOTS.items()}


def _png(draw: Callable[[Axes, Measurement, str, str], None], measurements: Labelled) -> bytes:
    figure = Figure(figsize=(7.0, 4.5), dpi=100, layout="constrained")
    FigureCanvasAgg(figure)
    axes = figure.add_subplot()
    for k, (label, m) in enumerate(measurements):
        draw(axes, m, label, f"C{k % 10}")
    axes.grid(alpha=0.3)
    axes.legend(fontsize="small")
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png")
    return buffer.getvalue()
