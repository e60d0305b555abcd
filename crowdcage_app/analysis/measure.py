"""Crowd measurements of a scene through PedPy: density, speed, N-t, flow.

:func:`measure_scene` resamples the scene on one frame grid
(:func:`~crowdcage_app.analysis.trajectory.resample`) and runs PedPy's own methods
on it, per frame:

* classic density in the area (``compute_classic_density``, 1/m^2);
* Voronoi density in the area (``compute_individual_voronoi_polygons`` clipped to
  the walkable area, then ``compute_voronoi_density``, 1/m^2);
* mean speed of the pedestrians in the area (``compute_individual_speed`` over
  ``2 n`` frames, ``n = round(speed_window * fps / 2)`` and at least 1, one-sided at
  the ends of a path, then ``compute_mean_speed_per_frame``, m/s).  PedPy writes 0
  where nobody is in the area; that is NaN here: there is no speed to average;
* N-t, the number of pedestrians that have crossed the line by each frame, each
  counted at their first crossing (``compute_n_t``);
* flow across the line (``compute_flow`` with windows of ``flow_window`` seconds,
  1/s, with the mean speed of those crossing): one value per interval, an interval
  running from one crossing to the last crossing of the next window, as PedPy
  defines them.

Voronoi cells are the expensive part, several times everything else together (the
README has the timings): by default they are computed
on every frame when the scene has at most :data:`VORONOI_SAMPLES` samples, else on
every n-th frame so that about that many are tessellated (NaN on the other frames);
``voronoi_step`` fixes n.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pandas as pd
import pedpy

from ..scene.model import Scene, SceneError
from .geometry import check_area, check_line, default_area, default_line
from .trajectory import Samples, resample, trajectory_data, walkable_area

#: Seconds over which an individual speed is measured (PedPy's ``2 * frame_step``).
SPEED_WINDOW = 0.4
#: Seconds per flow window (PedPy's ``delta_frame``).
FLOW_WINDOW = 1.0
#: Samples tessellated per scene when ``voronoi_step`` is not given.
VORONOI_SAMPLES = 250_000
#: Voronoi work is done in this many parts, each reported to ``progress``.
VORONOI_PARTS = 20
#: Stages besides the Voronoi parts: resampling, trajectory data, classic density,
#: individual speed, mean speed, N-t, flow.
_STAGES = 7

UNITS = {"time": "s", "classic_density": "1/m^2", "voronoi_density": "1/m^2",
         "mean_speed": "m/s", "nt": "pedestrians", "flow": "1/s", "area": "m", "line": "m"}


class AnalysisCancelled(SceneError):
    """The user stopped the analysis; nothing was measured."""


@dataclass(frozen=True)
class Measurement:
    """What :func:`measure_scene` measured, per frame ``F`` and per flow interval ``J``.

    Attributes
    ----------
    area : (m, 2) float64
        Corners of the measurement area.
    line : (2, 2) float64
        End points of the measurement line.
    fps : float
        Rate of the frame grid (the scene's highest).
    t0 : float
        Reference time of frame 0 (s).
    characters : int
        Characters in the analysis (those whose span holds a grid frame).
    frames : (F,) int64
        Grid frames ``0 .. F - 1``.
    time : (F,) float64
        Reference time of each frame, ``t0 + frames / fps``.
    classic_density, voronoi_density : (F,) float64
        Densities in the area, 1/m^2; Voronoi NaN where not computed.
    mean_speed : (F,) float64
        Mean speed in the area, m/s; NaN where nobody is in it.
    nt : (F,) int64
        Pedestrians that have crossed the line up to each frame.
    flow_start, flow_end : (J,) int64
        Frames each flow interval runs from and to (PedPy's intervals).
    flow, flow_speed : (J,) float64
        Flow across the line (1/s) and mean speed of those crossing (m/s) per interval.
    speed_frame_step, flow_frame_step : int
        PedPy's ``frame_step`` (speed) and ``delta_frame`` (flow).
    voronoi_step : int
        Voronoi cells on every ``voronoi_step``-th frame; 0 when not computed.
    walkable : str or None
        WKT of the walkable area the cells were clipped to (None without Voronoi).
    notes : tuple of str
        What the analysis assumed or left out.
    """

    area: np.ndarray
    line: np.ndarray
    fps: float
    t0: float
    characters: int
    frames: np.ndarray
    time: np.ndarray
    classic_density: np.ndarray
    voronoi_density: np.ndarray
    mean_speed: np.ndarray
    nt: np.ndarray
    flow_start: np.ndarray
    flow_end: np.ndarray
    flow: np.ndarray
    flow_speed: np.ndarray
    speed_frame_step: int
    flow_frame_step: int
    voronoi_step: int
    walkable: str | None
    notes: tuple[str, ...]

    @property
    def density_method(self) -> str:
        """``"voronoi"`` when Voronoi densities were computed, else ``"classic"``."""
        return "voronoi" if self.voronoi_step else "classic"

    def fundamental_diagram(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Density-speed pairs of the frames where both are defined.

        Returns
        -------
        frames : (k,) int64
        density : (k,) float64
            Voronoi density where computed, else classic (:attr:`density_method`).
        speed : (k,) float64
            Mean speed in the area.
        """
        density = self.voronoi_density if self.voronoi_step else self.classic_density
        keep = np.isfinite(density) & np.isfinite(self.mean_speed)
        return self.frames[keep], density[keep], self.mean_speed[keep]

    def summary(self) -> dict[str, float]:
        """Scalars to compare scenes by; NaN where there is nothing to average.

        Densities are averaged over all frames, the speed over the frames with
        someone in the area, the flow over the intervals.
        """
        return {
            "classic_density_mean": _stat(np.mean, self.classic_density),
            "classic_density_max": _stat(np.max, self.classic_density),
            "voronoi_density_mean": _stat(np.mean, self.voronoi_density),
            "voronoi_density_max": _stat(np.max, self.voronoi_density),
            "mean_speed": _stat(np.mean, self.mean_speed),
            "crossings": int(self.nt[-1]),
            "flow_mean": _stat(np.mean, self.flow),
            "flow_max": _stat(np.max, self.flow),
        }

    def to_json(self) -> dict:
        """The measurement as plain JSON values (NaN as ``None``), for ``json.dumps``."""
        fd_frames, fd_density, fd_speed = self.fundamental_diagram()
        return {
            "fps": self.fps, "t0": self.t0, "characters": self.characters,
            "area": self.area.tolist(), "line": self.line.tolist(),
            "frames": self.frames.tolist(), "time": _json(self.time),
            "classic_density": _json(self.classic_density),
            "voronoi_density": _json(self.voronoi_density),
            "mean_speed": _json(self.mean_speed), "nt": self.nt.tolist(),
            "flow": {"start_frame": self.flow_start.tolist(),
                     "end_frame": self.flow_end.tolist(),
                     "start_time": _json(self.t0 + self.flow_start / self.fps),
                     "end_time": _json(self.t0 + self.flow_end / self.fps),
                     "flow": _json(self.flow), "mean_speed": _json(self.flow_speed)},
            "fundamental_diagram": {"density_method": self.density_method,
                                    "frames": fd_frames.tolist(), "density": _json(fd_density),
                                    "speed": _json(fd_speed)},
            "summary": {k: _json(v) for k, v in self.summary().items()},
            "settings": {"speed_frame_step": self.speed_frame_step,
                         "flow_frame_step": self.flow_frame_step,
                         "voronoi_step": self.voronoi_step or None},
            "walkable_area": self.walkable, "units": UNITS, "notes": list(self.notes),
        }


def _stat(reduce: Callable[[np.ndarray], float], values: np.ndarray) -> float:
    finite = values[np.isfinite(values)]
    return float(reduce(finite)) if len(finite) else math.nan


def _json(values):
    """A float or an array of floats as JSON values, NaN as ``None``."""
    if np.ndim(values) == 0:
        return None if not math.isfinite(values) else values
    return [None if math.isnan(v) else v for v in np.asarray(values, dtype=np.float64).tolist()]


class _Progress:
    """Reports each finished stage to ``progress`` and stops when ``cancelled()``."""

    def __init__(self, total: int, progress: Callable[[int, int], None] | None,
                 cancelled: Callable[[], bool] | None):
        self.total, self.done = total, 0
        self.progress, self.cancelled = progress, cancelled
        self.check()

    def check(self) -> None:
        if self.cancelled is not None and self.cancelled():
            raise AnalysisCancelled("analysis cancelled")

    def advance(self) -> None:
        self.done += 1
        if self.progress is not None:
            self.progress(self.done, self.total)
        self.check()


def measure_scene(scene: Scene, area: np.ndarray | None = None, line: np.ndarray | None = None,
                  *, voronoi: bool = True, voronoi_step: int | None = None,
                  speed_window: float = SPEED_WINDOW, flow_window: float = FLOW_WINDOW,
                  progress: Callable[[int, int], None] | None = None,
                  cancelled: Callable[[], bool] | None = None) -> Measurement:
    """Densities, speed, N-t and flow of ``scene`` through PedPy (module docstring).

    Parameters
    ----------
    scene : Scene
        A valid scene; it is not changed.
    area : (m, 2) float64, optional
        Convex measurement area; default :func:`~.geometry.default_area`.
    line : (2, 2) float64, optional
        Measurement line; default :func:`~.geometry.default_line` of the area.
    voronoi : bool
        Compute Voronoi densities (the slow part).
    voronoi_step : int, optional
        Voronoi cells on every ``voronoi_step``-th frame, >= 1; default: every frame
        up to :data:`VORONOI_SAMPLES` samples, fewer frames beyond.
    speed_window, flow_window : float
        Seconds over which an individual speed is measured, and per flow window.
    progress : callable, optional
        ``progress(done, total)`` after each stage, ``done`` counting up to ``total``.
    cancelled : callable, optional
        Polled between stages; when it returns True the analysis stops.

    Raises
    ------
    SceneError
        Bad area, line or step (the message names it and the allowed range), a
        scene without path points, or a Voronoi tessellation that cannot be made.
    AnalysisCancelled
        ``cancelled()`` returned True.
    """
    area, line = _setup(scene, area, line)
    _check_options(voronoi_step, speed_window, flow_window)
    steps = _Progress(_STAGES + (VORONOI_PARTS if voronoi else 0), progress, cancelled)
    samples = resample(scene)
    steps.advance()
    traj = trajectory_data(scene, samples)
    steps.advance()
    measured = _measure(traj, samples, area, line, speed_window, flow_window, steps)
    notes = [f"{samples.dropped} characters are shorter than one frame at {samples.fps:g} "
             f"fps and are left out"] if samples.dropped else []
    step, density, wkt = 0, np.full(len(measured["classic_density"]), np.nan), None
    if voronoi:
        step = voronoi_step or max(1, math.ceil(len(samples.frame) / VORONOI_SAMPLES))
        density, wkt, more = _voronoi(scene, samples, traj, area, int(step), steps)
        notes += more
        if voronoi_step is None and step > 1:
            notes.append(f"Voronoi density on frames 0, {step}, {2 * step}, ... only: "
                         f"{len(samples.frame)} samples are more than {VORONOI_SAMPLES}; a "
                         f"voronoi step of 1 computes every frame")
    frames = np.arange(len(density), dtype=np.int64)
    return Measurement(area=area, line=line, fps=samples.fps, t0=samples.t0,
                       characters=scene.n_characters - samples.dropped, frames=frames,
                       time=samples.time(frames), voronoi_density=density, voronoi_step=int(step),
                       walkable=wkt, notes=tuple(notes), **measured)


def _check_options(voronoi_step, speed_window: float, flow_window: float) -> None:
    if voronoi_step is not None and not (isinstance(voronoi_step, (int, np.integer))
                                         and voronoi_step >= 1):
        raise SceneError(f"voronoi step must be a whole number of frames >= 1, "
                         f"got {voronoi_step!r}")
    for name, value in (("speed window", speed_window), ("flow window", flow_window)):
        if not (value > 0 and math.isfinite(value)):
            raise SceneError(f"{name} must be a positive number of seconds, got {value!r}")


def _setup(scene: Scene, area, line) -> tuple[np.ndarray, np.ndarray]:
    """The checked area and line, the defaults for those not given."""
    if scene.n_points == 0:
        raise SceneError("the scene has no path points to analyse")
    extent = scene.extent()
    polygon = check_area(default_area(scene) if area is None else area, extent)
    corners = np.asarray(polygon.exterior.coords, dtype=np.float64)[:-1]
    segment = check_line(default_line(scene, corners) if line is None else line, extent)
    return corners, np.asarray(segment.coords, dtype=np.float64)


def _measure(traj: pedpy.TrajectoryData, samples: Samples, area: np.ndarray,
             line: np.ndarray, speed_window: float, flow_window: float,
             steps: _Progress) -> dict:
    """Classic density, mean speed, N-t and flow: the ``Measurement`` fields they fill."""
    fps = samples.fps
    m_area, m_line = pedpy.MeasurementArea(area), pedpy.MeasurementLine(line)
    classic = pedpy.compute_classic_density(traj_data=traj, measurement_area=m_area)
    classic = classic.density.to_numpy(dtype=np.float64)
    steps.advance()
    speed_step = max(1, round(speed_window * fps / 2))
    speed = pedpy.compute_individual_speed(
        traj_data=traj, frame_step=speed_step,
        speed_calculation=pedpy.SpeedCalculation.BORDER_SINGLE_SIDED)
    steps.advance()
    mean = pedpy.compute_mean_speed_per_frame(traj_data=traj, individual_speed=speed,
                                              measurement_area=m_area)
    mean_speed = np.where(classic > 0, mean.speed.to_numpy(dtype=np.float64), np.nan)
    steps.advance()
    nt, crossing = pedpy.compute_n_t(traj_data=traj, measurement_line=m_line)
    counts = nt.cumulative_pedestrians.to_numpy(dtype=np.int64)
    steps.advance()
    flow_step = max(1, round(flow_window * fps))
    flow = _flow(counts, nt, crossing, speed, flow_step, fps)
    steps.advance()
    return dict(classic_density=classic, mean_speed=mean_speed, nt=counts,
                speed_frame_step=speed_step, flow_frame_step=flow_step, **flow)


def _flow(counts: np.ndarray, nt: pd.DataFrame, crossing: pd.DataFrame, speed: pd.DataFrame,
          delta: int, fps: float) -> dict:
    """PedPy's flow per interval, with the intervals' frames, which it does not return."""
    start, end = _flow_intervals(counts, delta)
    if len(start) == 0:  # PedPy's compute_flow needs a crossing to start from
        table = pd.DataFrame(columns=["flow", "mean_speed"], dtype=np.float64)
    else:
        table = pedpy.compute_flow(nt=nt, crossing_frames=crossing, individual_speed=speed,
                                   delta_frame=delta, frame_rate=fps)
    return dict(flow_start=start, flow_end=end, flow=table.flow.to_numpy(dtype=np.float64),
                flow_speed=table.mean_speed.to_numpy(dtype=np.float64))


def _flow_intervals(counts: np.ndarray, delta: int) -> tuple[np.ndarray, np.ndarray]:
    """Frames of PedPy's flow intervals, ``(J,)`` int64 each.

    ``compute_flow`` looks at N-t every ``delta`` frames after the first crossing
    (frame ``f0``) up to the last frame; where N-t has grown since the last look, an
    interval ends one frame after the frame N-t reached its current value, and the
    next interval starts there.

    Parameters
    ----------
    counts : (F,) int64
        N-t per frame, frame 0 first.
    """
    if counts[-1] == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    first = int(np.argmax(counts > 0))
    passed = counts[np.arange(first + delta, len(counts) - 1, delta)]
    passed = passed[passed != np.r_[0, passed[:-1]]]
    end = (np.searchsorted(counts, passed, side="left") + 1).astype(np.int64)
    return np.r_[first, end[:-1]].astype(np.int64), end


def _voronoi(scene: Scene, samples: Samples, traj: pedpy.TrajectoryData, area: np.ndarray,
             step: int, steps: _Progress) -> tuple[np.ndarray, str, list[str]]:
    """Voronoi density per frame (NaN off the ``step`` grid), the walkable WKT, notes."""
    walkable, notes = walkable_area(scene, samples.points)
    chosen = np.flatnonzero(samples.frame % step == 0)
    chosen = chosen[np.argsort(samples.frame[chosen], kind="stable")]
    _check_distinct(scene, samples, chosen)
    data, frame_of_row = traj.data.iloc[chosen][["id", "frame", "x", "y"]], samples.frame[chosen]
    n_frames = int(samples.frame.max()) + 1
    density = np.full(n_frames, np.nan)
    density[::step] = 0.0  # a frame without anyone in the scene stays at zero
    m_area = pedpy.MeasurementArea(area)
    # Cells of one frame do not depend on other frames: the parts give PedPy's result.
    for frames in np.array_split(np.arange(0, n_frames, step), VORONOI_PARTS):
        if len(frames):
            lo = np.searchsorted(frame_of_row, frames[0], side="left")
            hi = np.searchsorted(frame_of_row, frames[-1], side="right")
            if hi > lo:
                found = _voronoi_density(pedpy.TrajectoryData(data.iloc[lo:hi], samples.fps),
                                         walkable, m_area)
                found = found[found.frame % step == 0]  # PedPy fills frames between with 0
                density[found.frame.to_numpy()] = found.density.to_numpy(dtype=np.float64)
        steps.advance()
    return density, walkable.polygon.wkt, notes


def _voronoi_density(traj: pedpy.TrajectoryData, walkable: pedpy.WalkableArea,
                     m_area: pedpy.MeasurementArea) -> pd.DataFrame:
    """PedPy's Voronoi density per frame of ``traj``: columns ``frame``, ``density``."""
    cells = pedpy.compute_individual_voronoi_polygons(traj_data=traj, walkable_area=walkable)
    density, _ = pedpy.compute_voronoi_density(individual_voronoi_data=cells,
                                               measurement_area=m_area)
    return density


def _check_distinct(scene: Scene, samples: Samples, rows: np.ndarray) -> None:
    """Raise when two pedestrians stand at one point: GEOS has no Voronoi cells then."""
    x, y, frame = samples.points[rows, 0], samples.points[rows, 1], samples.frame[rows]
    order = np.lexsort((y, x, frame))
    same = ((frame[order][1:] == frame[order][:-1]) & (x[order][1:] == x[order][:-1])
            & (y[order][1:] == y[order][:-1]))
    if same.any():
        k = int(np.argmax(same))
        a, b = samples.character[rows[order[k]]], samples.character[rows[order[k + 1]]]
        raise SceneError(f"{scene.describe(int(a))} and {scene.describe(int(b))} stand at the "
                         f"same point at {samples.time(frame[order[k]]):.3f} s: Voronoi cells "
                         f"are undefined; analyse with --no-voronoi")
