"""Temporal cages: the drag solve (eq. 10) and temporal snapback (eq. 11).

A temporal cage lives in (reference time, track row) space and its boundary vertices
``u (n, 2)`` move along time only, so the unknowns are ``u_hat_x (n,)``.  A point on
a time track with mean value coordinates ``mu (n,)`` and padding weight ``gamma``
gets the new time

    t_hat = gamma * (mu @ u_hat_x) + (1 - gamma) * t,

affine in ``u_hat_x``; :func:`~.temporal_rows.time_rows` writes it as ``rows @ u_hat_x
+ consts`` (:mod:`.temporal_rows`), which is how handles (vertex ``i``: the unit row; a point on a track: its row) and
synchronisation constraints (eq. 2, ``t_a = t_b + g``; a side outside the cage is a
constant, ``gamma = 0``) enter.

Drag (eq. 10): minimise ``|D u_hat - h|^2 + wc'^2 |F u_hat + f0 - f|^2 +
wm'^2 |G u_hat - g|^2`` with ``D`` the cyclic differences along the boundary, ``h =
D u`` the rest intervals, ``F, f0`` the handles and ``G, g`` the synchronisations.
Moving every vertex by the same amount costs nothing in the first term, so a drag
with no pins is a pure time shift.  :class:`TemporalProblem` factors the normal
matrix once per handle set; :meth:`TemporalProblem.solve` is then one back
substitution.  When no handle decides the shift, the rest mean time is kept (see
``_NormalEquations``).

Snapback (eq. 11): the same energy with the active handle's weight reduced, as a QP
in OSQP with

* interval ratios ``h_min <= (u_hat_{i+1} - u_hat_i) / (u_{i+1} - u_i) <= h_max``.
  Along a counter-clockwise cage the bottom edges run forwards in time and the top
  edges backwards (``u_{i+1} < u_i``); multiplying out by the signed rest interval
  keeps the ratio's meaning on both (and makes the orientation irrelevant): every
  interval keeps its direction and is scaled by a factor in the range.  An interval
  shorter than ``min_interval`` (a vertical edge, spanning tracks at one instant)
  has no tempo to keep and its ratio would be noise, so it is bounded in absolute
  terms instead: ``|u_hat_{i+1} - u_hat_i| <= h_max * min_interval`` -- it may tilt,
  a little, either way.
* monotonicity: boundary ratios do not keep time running forwards inside the cage
  (mean value coordinates are negative in concave cages, and the padding blend
  compresses time where a shifted cage meets the unmoved outside), so for each pair
  of consecutive frames ``(p, q)`` of one track that involves an enclosed point,
  ``t_hat_q - t_hat_p >= min_rate * (t_q - t_p)``, linear in ``u_hat_x``.  A cage
  may enclose 10^6 frames, so these rows enter the QP lazily: it starts with the
  pairs most sensitive to the vertices, and after each solve the most violated pairs
  of distinct directions are added (cutting planes) until a check of every pair
  finds none; rows stay for later calls.  The checks are exact but cheap:
  consecutive pairs have nearly equal rows, and
  :class:`~crowdcage_app.solve.smooth_constraints.SmoothConstraints` bounds blocks
  of them at once, evaluating only the blocks near their floor; while many pairs
  are violated, a round looks only in the blocks of lowest bound.  A pair added for a
  small violation is held as far above the floor in the QP (``TAIL_MARGIN``), for
  its neighbours along the track.

Guarantee: the rest configuration satisfies every constraint (ratio 1, rate 1;
strictly when ``h_min < 1 < h_max``), and the feasible set is convex, so whatever
tolerance the QP solver leaves is removed by pulling its answer back along the
segment to the rest times, just far enough for every interval and every pair to
hold.  The returned times therefore increase strictly along every track (rate
``>= min_rate``), checked on all pairs before returning.

A QP with new rows is solved by the interior-point Clarabel, whose answer, primal
and dual, warm-starts OSQP for later calls with the same rows, where only ``q``
changes.  ADMM is slow on degenerate optima, and a time floor active along a stretch
of frames is one (consecutive pairs give nearly parallel rows), so when OSQP reaches
``max_iter`` Clarabel solves that QP too (:mod:`.warm_qp`).  Only when both fail does snapback raise
:class:`~crowdcage_app.solve.snapback.SnapbackError`, as the spatial one does; the
caller keeps the times before the drag.

``solve`` is the interactive drag and guarantees nothing; ``snapback`` runs on
release.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.sparse as sp

from .smooth_constraints import SmoothConstraints
from .snapback import SnapbackError
from .temporal_rows import TrackPoints, interval_ratios, time_rows
from .warm_qp import WarmQP

#: A rate this far below its floor counts as on it: the pairs' block bounds, which
#: certify most pairs without evaluating them, are exact only to rounding, so a frame
#: they passed could be found 1e-16 below by an exact evaluation later.
ROUNDING = 1e-12
#: A pair joins the QP when its rate is this far (times ``min_rate``) below the floor.
#: Smaller violations are within the QP solvers' accuracy and the pull-back removes
#: them; chasing them made every re-solve find new ones (at 1e-6 a warm Table 2 row e
#: snapback took 3 rounds where 1e-4 takes 1).
ADD_TOLERANCE = 1e-4
#: The rows added in one cutting-plane round differ in direction: each has ``|cos| <=``
#: this with every row added before it in the round.  The most violated pairs are
#: neighbouring frames with nearly parallel rows, which add little and slow the QP
#: down (row e's first snapback took 37 rounds with the plain n most violated, 16
#: with distinct ones, which also took the QPs a fiftieth of the time).
DISTINCT_COS = 0.95
#: A round picks the rows it adds among this many candidates per row it may add: the
#: worst pair of each block, most violated first.  Distinct directions need a wide
#: pool (row e: 6 rounds with 200, 9 with 50).
CANDIDATES = 200
#: A round looks for its candidates first in this many blocks of pairs, those of
#: lowest bound, where the most violated pairs are; only when none of them holds a
#: pair to add are all blocks evaluated (row e: 6 rounds with 4,096, 9 with 2,048).
FIRST_BLOCKS = 4096
#: A pair added for a violation of at most this (times ``min_rate``) is held that far
#: above the floor in the QP.  It stands for its track's frames nearby, whose rates
#: dip between the frames the QP sees: once the QP moves, they fall below by about
#: as much again, and the late rounds added them one a round, each round's violation
#: a third of the last (row e: 9 rounds without, 6 with).  The margins are as small
#: as those violations, so the answer stays the optimum to about ``1e-4`` of the
#: energy, and the pull-back still makes every pair hold exactly.
TAIL_MARGIN = 0.1


@dataclass(frozen=True)
class TemporalResult:
    """What a temporal snapback did.

    Attributes
    ----------
    method : str
        ``"unchanged"`` (the drag was within range), ``"unconstrained"`` (the
        snapback energy's minimiser is) or ``"qp"``.
    iterations : int
        OSQP (and Clarabel) iterations over all rounds.
    rounds : int
        QP solves (1 + the cutting-plane rounds that added monotonicity rows).
    monotone_rows : int
        Monotonicity rows in the QP after the call.
    rebuilt : bool
        Whether the QP's rows changed in this call (first call, or rows added), so
        that Clarabel solved it afresh.
    fallbacks : int
        QP solves that Clarabel finished because OSQP reached ``max_iter``.
    pullback : float
        Fraction of the QP's step from the rest times that was kept (1: none needed).
    ratio_min, ratio_max : float
        Extreme interval ratios over the intervals longer than ``min_interval``.
    rate_min : float
        Smallest ``(t_hat_q - t_hat_p) / (t_q - t_p)`` over the pairs (inf without).
    qp_seconds : float
        The solvers' own setup and solve time.
    seconds : float
        Wall time of the call.
    success : bool
        False only inside a :class:`SnapbackError`.
    message : str
    """

    method: str
    iterations: int
    rounds: int
    monotone_rows: int
    rebuilt: bool
    fallbacks: int
    pullback: float
    ratio_min: float
    ratio_max: float
    rate_min: float
    qp_seconds: float
    seconds: float
    success: bool = True
    message: str = ""


class TemporalProblem:
    """A temporal cage with a fixed set of handles: drag solves and snapback.

    Parameters
    ----------
    boundary : (n, 2) float64
        Rest boundary in (time, track row); only the times are used.
    handle_rows : (h, n) float64
        One row per handle (:func:`vertex_rows`, or :func:`time_rows` of a track point).
    handle_consts : (h,) float64, optional
        The handles' constants (default zero): a handle's time is
        ``handle_rows @ u_hat_x + handle_consts``.
    sync : ((s, n), (s,)) float64, optional
        :func:`sync_rows`: ``rows @ u_hat_x = rhs`` softly, weight ``wm``.
    track : TrackPoints, optional
        The points whose times must keep increasing (:func:`track_points`).
    wc, wm : float
        Weights ``wc'`` of the handles and ``wm'`` of the synchronisations.
    h_range : (float, float)
        ``(h_min, h_max)``, ``0 < h_min <= 1 <= h_max``.
    active : int, optional
        The dragged handle, whose weight snapback multiplies by ``active_scale``.
    active_scale : float
        See ``active``.
    min_rate : float
        Floor on ``(t_hat_q - t_hat_p) / (t_q - t_p)`` for consecutive frames, in (0, 1).
    min_interval : float, optional
        Rest intervals shorter than this (seconds) are bounded in absolute terms;
        default 1% of the cage's time extent.
    max_iter : int
        OSQP iterations per solve; then Clarabel finishes it.
    origin : (n,) float64, optional
        Unknowns at which every constraint holds, from which the QP steps and to which
        the pull-backs shrink; default the rest boundary times (``n = m``).  Given, the
        unknowns are the boundary times and then ``n - m`` more (local controls), which
        only handles, synchronisations and track points see.
    handle_weights : (h,) float64, optional
        Per-handle weights instead of ``wc`` for all.
    hard : (h,) bool, optional
        Handles that :meth:`solve` meets exactly (equality constraints); the snapback's
        QP keeps them at their weights unless they are ``held``.
    held : (h,) bool, optional
        Handles the snapback keeps exactly too (pins): equality rows of its QP, and
        its answers are put back onto them.  Their targets must hold at ``origin``.

    Attributes
    ----------
    u : (n,) float64
        Rest boundary times.
    lo, hi : (n,) float64
        Bounds on the intervals ``u_hat_{i+1} - u_hat_i`` (module docstring).
    min_interval : float
    pairs : (q, 2) int64
        The monotonicity pairs (``track.pairs``).
    working : (w,) int64
        Indices into ``pairs`` of the rows in the QP; grows over snapback calls.
    """

    def __init__(self, boundary: np.ndarray, handle_rows: np.ndarray,
                 handle_consts: np.ndarray | None = None, *,
                 sync: tuple[np.ndarray, np.ndarray] | None = None,
                 track: TrackPoints | None = None, wc: float = 100.0, wm: float = 20.0,
                 h_range: tuple[float, float] = (0.3, 3.0), active: int | None = None,
                 active_scale: float = 0.1, min_rate: float = 0.1,
                 min_interval: float | None = None, max_iter: int = 2500,
                 origin: np.ndarray | None = None, handle_weights: np.ndarray | None = None,
                 hard: np.ndarray | None = None, held: np.ndarray | None = None) -> None:
        boundary = np.asarray(boundary, dtype=np.float64)
        if boundary.ndim != 2 or boundary.shape[1] != 2 or len(boundary) < 3:
            raise ValueError(f"boundary: expected shape (n, 2) with n >= 3, got {boundary.shape}")
        if not np.isfinite(boundary).all():
            raise ValueError("boundary: contains NaN or infinity")
        rest = boundary[:, 0].copy()
        m = self.m = len(rest)
        self.u = u = rest if origin is None else np.asarray(origin, dtype=np.float64).reshape(-1)
        n = self.n = len(u)
        if n < m or not np.isfinite(u).all():
            raise ValueError(f"origin: expected at least {m} finite unknowns, got {u.shape}")
        F = np.asarray(handle_rows, dtype=np.float64).reshape(-1, n)
        self._f0 = (np.zeros(len(F)) if handle_consts is None
                    else np.asarray(handle_consts, dtype=np.float64).reshape(len(F)))
        G, g = ((np.zeros((0, n)), np.zeros(0)) if sync is None
                else (np.asarray(sync[0], float).reshape(-1, n), np.asarray(sync[1], float)))
        h_min, h_max = map(float, h_range)
        if not 0 < h_min <= 1 <= h_max:
            raise ValueError(f"h_range: need 0 < h_min <= 1 <= h_max, got {h_range}")
        if not 0 < min_rate < 1:
            raise ValueError(f"min_rate: must be in (0, 1), got {min_rate}")
        if active is not None and not 0 <= active < len(F):
            raise ValueError(f"active: handle {active} out of range 0..{len(F) - 1}")
        for name, a in (("handle_rows", F), ("handle_consts", self._f0), ("sync", G),
                        ("sync", g)):
            if not np.isfinite(a).all():
                raise ValueError(f"{name}: contains NaN or infinity")

        self._F = F
        # Cyclic differences of the boundary, (D u)_i = u_{i+1} - u_i (nothing of the
        # unknowns after it); h: the rest intervals.
        self._D = np.hstack([np.roll(np.eye(m), 1, axis=1) - np.eye(m), np.zeros((m, n - m))])
        self._h = self._D[:, :m] @ rest
        self._rest = rest
        if handle_weights is None:
            weights = np.full(len(F), float(wc))
        else:
            weights = np.asarray(handle_weights, dtype=np.float64).reshape(len(F)).copy()
            if not (np.isfinite(weights).all() and (weights >= 0).all()):
                raise ValueError("handle_weights: must be finite and >= 0")
        self._drag = _NormalEquations(self._D, self._h, F, weights, G, g, float(wm), u, hard)
        held = np.zeros(len(F), dtype=bool) if held is None else np.asarray(held, dtype=bool)
        self._held = held & (np.abs(F).max(axis=1, initial=0.0) > 0)
        # Least-norm correction onto the held handles' targets: x + H r.
        self._held_fix = np.linalg.pinv(F[self._held]) if self._held.any() else np.zeros((n, 0))
        self._held_bound = np.zeros(int(self._held.sum()))
        if active is not None:
            weights[active] *= active_scale
        self._snap = _NormalEquations(self._D, self._h, F, weights, G, g, float(wm), u)

        # Interval bounds (module docstring): signed ratios, absolute for short ones.
        extent = float(rest.max() - rest.min())
        self.min_interval = 0.01 * extent if min_interval is None else float(min_interval)
        self._long = np.abs(self._h) >= self.min_interval
        self.lo = np.where(self._long, np.minimum(h_min * self._h, h_max * self._h),
                           -h_max * self.min_interval)
        self.hi = np.where(self._long, np.maximum(h_min * self._h, h_max * self._h),
                           h_max * self.min_interval)
        # The origin's intervals: the pull-backs need every constraint to hold there, so
        # an origin outside the range (the range narrowed since) widens it to take it in.
        self._d0 = self._D @ u
        self.lo, self.hi = np.minimum(self.lo, self._d0), np.maximum(self.hi, self._d0)

        # Monotonicity pairs: t_hat_q - t_hat_p = (R_q - R_p) u_hat + (C_q - C_p).
        if track is None:
            track = TrackPoints(np.zeros((0, n)), np.zeros(0), np.zeros(0),
                                np.zeros((0, 2), np.int64), np.zeros(0, np.int64))
        self.pairs = np.asarray(track.pairs, dtype=np.int64).reshape(-1, 2)
        k = len(track.t)
        if np.shape(track.mu) != (k, n) or np.shape(track.gamma) != (k,):
            raise ValueError(f"track: mu must be ({k}, {n}) and gamma ({k},), got "
                             f"{np.shape(track.mu)} and {np.shape(track.gamma)}")
        if not (np.isfinite(track.mu).all() and np.isfinite(track.t).all()
                and ((track.gamma >= 0) & (track.gamma <= 1)).all()):
            raise ValueError("track: mu and t must be finite and gamma in [0, 1]")
        if len(self.pairs) and not (0 <= self.pairs.min() and self.pairs.max() < k):
            raise ValueError(f"track: pair index out of range 0..{k - 1}")
        R, C = time_rows(track.mu, track.gamma, track.t)
        p, q = self.pairs[:, 0], self.pairs[:, 1]
        dt = track.t[q] - track.t[p]
        if not (dt > 0).all():
            raise ValueError("track: times must increase along every pair")
        # A pair's constraint is its rate above the floor, (t_hat_q - t_hat_p) /
        # (t_q - t_p) - min_rate >= 0: one scale for every pair, whatever its frame step.
        self._min_rate = float(min_rate)
        rate_rows = (R[q] - R[p]) / dt[:, None]
        self._rates = SmoothConstraints(rate_rows, (C[q] - C[p]) / dt - self._min_rate, u)
        # Seed the working set with the n/2 pairs whose rate reacts most to the
        # vertices.  More seeds cost more than the extra cutting-plane round they save
        # (measured: n = 40 warm snapback 0.6 ms with n/2 seeds, 3.4 ms with 2n): rows
        # of neighbouring frames are nearly parallel and slow OSQP down.
        sensitivity = np.abs(rate_rows).sum(axis=1)
        self.working = np.sort(np.argsort(-sensitivity, kind="stable")[:n // 2])
        self._in_working = np.zeros(len(self.pairs), dtype=bool)
        self._in_working[self.working] = True
        self._margins = np.zeros(len(self.pairs))      # above the floor, in the QP
        self._qp = WarmQP(max_iter)
        self._energy = self._snap          # whose quadratic form the OSQP problem has

    # -- drag (eq. 10) --------------------------------------------------------------
    def solve(self, targets: np.ndarray) -> np.ndarray:
        """Boundary times that minimise eq. (10) for the handle targets.

        Parameters
        ----------
        targets : (h,) float64
            Target time of each handle.

        Returns
        -------
        (n,) float64
        """
        return self._drag.solve(self._targets(targets))

    def cut_back(self, start: np.ndarray, end: np.ndarray) -> tuple[np.ndarray, float]:
        """The point of the segment from ``start`` to ``end`` nearest ``end`` at which every
        constraint holds, and its fraction of the way.

        Every constraint is affine in the unknowns, so along the segment each one holds
        up to an exact fraction; only those broken at ``end`` can stop it.

        Parameters
        ----------
        start : (n,) float64
            Unknowns at which every constraint holds (the last frame).
        end : (n,) float64

        Returns
        -------
        x : (n,) float64
        fraction : float
            In [0, 1]; 1 when ``end`` holds already.
        """
        start, end = (np.asarray(a, dtype=np.float64).reshape(self.n) for a in (start, end))
        d0, d1 = self._D @ start, self._D @ end
        index, values = self._rates.below(end)
        s0 = np.concatenate([d0 - self.lo, self.hi - d0, self._rates.values(start, index)])
        s1 = np.concatenate([d1 - self.lo, self.hi - d1, values])
        bad = s1 < 0
        if not bad.any():
            return end.copy(), 1.0
        kept = float(np.clip(np.min(np.maximum(s0[bad], 0.0) / (s0[bad] - s1[bad])), 0.0, 1.0))
        kept *= 1 - 1e-9          # a hair short of the limit: rounding cannot tip it over
        return start + kept * (end - start), kept

    def handle_times(self, x: np.ndarray) -> np.ndarray:
        """``(h,)`` the handles' times at the unknowns ``x (n,)``."""
        return self._F @ np.asarray(x, dtype=np.float64).reshape(self.n) + self._f0

    def intervals_hold(self, x: np.ndarray) -> bool:
        """Every boundary interval within its bounds at ``x (n,)``."""
        return self._intervals_hold(np.asarray(x, dtype=np.float64).reshape(self.n))

    def feasible(self, x: np.ndarray) -> bool:
        """Every interval in range and every pair's rate at or above the floor at ``x``."""
        return self._lowest(np.asarray(x, dtype=np.float64).reshape(self.n)) >= -ROUNDING

    # -- snapback (eq. 11) ----------------------------------------------------------
    def snapback(self, targets: np.ndarray, start: np.ndarray | None = None,
                 energy: str = "snap") -> tuple[np.ndarray, TemporalResult]:
        """Boundary times within the interval range with time increasing on every track.

        Parameters
        ----------
        targets : (h,) float64
            Handle targets at release.
        start : (n,) float64, optional
            The dragged boundary times (default :meth:`solve` of ``targets``); returned
            unchanged when it already satisfies every constraint.
        energy : {"snap", "drag"}
            ``"snap"``: eq. (11), the active handle's weight reduced; ``"drag"``: eq. (10)
            as it is, which projects a drag frame into the range with its handles at
            full weight.

        Returns
        -------
        u_hat_x : (n,) float64
        result : TemporalResult

        Raises
        ------
        SnapbackError
            Neither OSQP nor Clarabel solved the QP; ``start`` is then what to keep.
        """
        t0 = time.perf_counter()
        if energy not in ("snap", "drag"):
            raise ValueError(f"energy: 'snap' or 'drag', got {energy!r}")
        equations = self._snap if energy == "snap" else self._drag
        if equations is not self._energy:
            self._energy = equations
            self._qp.forget()
        f = self._targets(targets)
        bound = f[self._held] - self._F[self._held] @ self.u
        if not np.array_equal(bound, self._held_bound):
            self._held_bound = bound
            self._qp.forget()
        if start is None:
            start = self._drag.solve(f)
        start = np.asarray(start, dtype=np.float64)
        if start.shape != (self.n,) or not np.isfinite(start).all():
            raise ValueError(f"start: expected {self.n} finite times, got shape {start.shape}")
        low = self._lowest(start)
        if low >= -ROUNDING:
            return start.copy(), self._result(start, t0, "unchanged", low)
        # With the active handle's weight reduced the energy's own minimiser may be
        # within range already (up to rounding, which the pull-back removes).  The
        # intervals are checked first: they usually rule it out at no cost.
        free = self._onto_held(equations.solve(f), f)
        within = self._interval_pull_back(free)
        tolerance = -ADD_TOLERANCE * self._min_rate
        # Then the pairs' least value, which costs a few blocks' evaluation where the
        # pull-back's list of every pair below the floor would cost them all.
        if within[1] >= 1 - 1e-6 and self._rates.minimum(free) >= tolerance:
            x, kept = self._pull_back(free)
            low = self._lowest(x)
            if kept >= 1 - 1e-6 and low >= 0:
                return x, self._result(x, t0, "unconstrained", low, kept)
        # The QP's unknown is the step from the rest times: with absolute times (a
        # cage at minute 5 of a scene) the gradient terms would be ~1e6 and cancel, and
        # the solvers' relative tolerances would be relative to that.
        q = 2.0 * (equations.Q @ self.u - equations.rhs(f))
        stats = {"iterations": 0, "rounds": 0, "rebuilt": False, "fallbacks": 0,
                 "qp_seconds": 0.0}
        x = free
        while True:
            # Cutting planes: the n most violated pairs of distinct directions join
            # the QP (their neighbours often follow without being added), and only a
            # check of every pair that finds none to add ends the rounds
            # (_violations).  Before the first solve the check is at the
            # unconstrained minimiser, and only if no row of the QP excludes it yet
            # is its worst pair added, lest the QP return it; otherwise the rows stay
            # as they are, so that a warm call need not set OSQP up again.
            if stats["rounds"]:
                bounds = self._rates.bounds(x)
                low_pairs = self._violations(x, bounds, tolerance)
                index, values = low_pairs
                take = self.n
            elif self._intervals_hold(x) and (self._rates.values(x, self.working) >= 0).all():
                index, values = self._rates.below(x, tolerance)
                take = 1
            else:
                index, values, take = np.zeros(0, np.int64), np.zeros(0), 0
            missing = ~self._in_working[index] & (values < tolerance)
            if stats["rounds"] and not missing.any():
                break
            added = self._distinct(self._worst_per_block(index[missing], values[missing]), take)
            if stats["rounds"]:
                shortfall = -self._rates.values(x, added)
                small = shortfall <= TAIL_MARGIN * self._min_rate
                self._margins[added[small]] = shortfall[small]
            self.working = np.union1d(self.working, added)
            self._in_working[added] = True
            step = self._solve_qp(q, stats)
            if step is None:
                why = "neither OSQP nor Clarabel solved the QP"
                raise SnapbackError(f"temporal snapback failed: {why}", self._result(
                    start, t0, "qp", self._rates.minimum(start), 0.0, why=why, **stats))
            x = self._onto_held(self.u + step, f)
        x, kept = self._pull_back(x, low_pairs)
        low = self._lowest(x, self._rates.toward_origin(bounds, kept))
        if low < 0:
            why = "the pulled-back times still break a constraint"
            raise SnapbackError(f"temporal snapback failed: {why}", self._result(
                start, t0, "qp", self._rates.minimum(start), kept, why=why, **stats))
        return x, self._result(x, t0, "qp", low, kept, **stats)

    def _solve_qp(self, q: np.ndarray, stats: dict) -> np.ndarray | None:
        """The step from the rest times solving the QP over the working set, or None
        (:class:`~crowdcage_app.solve.warm_qp.WarmQP`: warm while the rows stay)."""
        stats["rounds"] += 1
        return self._qp.solve(q, len(self.working), self._qp_matrices, stats)

    # -- internals --------------------------------------------------------------------
    def _violations(self, x: np.ndarray, bounds: np.ndarray, tolerance: float
                    ) -> tuple[np.ndarray, np.ndarray]:
        """Pairs to add at ``x``, or every pair below the floor there, with their values.

        ``bounds`` are the pairs' block bounds at ``x``.  While the QP's answer is far
        from feasible most blocks hold violated pairs, and evaluating them all would
        only rank pairs that the round will not add: first, in each of the
        :data:`FIRST_BLOCKS` blocks of lowest bound, the pair its parabola puts lowest
        is evaluated, and if one missing from the working set is below ``tolerance``
        these are the candidates.  Otherwise every uncertain block is evaluated, a
        complete check (the only one that can end the cutting planes).

        Returns
        -------
        index : (j,) int64
        values : (j,) float64
            Grouped by block.
        """
        order = self._rates.uncertain(bounds, first=FIRST_BLOCKS)
        index = self._rates.likely_lowest(x, order[:FIRST_BLOCKS])
        values = self._rates.values(x, index)
        if (~self._in_working[index] & (values < tolerance)).any():
            return index, values
        index, values = self._rates.evaluate(x, order)
        low = values < 0
        return index[low], values[low]

    def _worst_per_block(self, index: np.ndarray, values: np.ndarray) -> np.ndarray:
        """The pairs ``index`` (grouped by block, as evaluated) most violated first,
        only the worst of each block: a block's pairs are consecutive frames with
        nearly parallel rows."""
        if not len(index):
            return index
        block = index // self._rates.block
        starts = np.flatnonzero(np.r_[True, block[1:] != block[:-1]])
        least = np.minimum.reduceat(values, starts)
        at = np.flatnonzero(values == np.repeat(least, np.diff(np.r_[starts, len(values)])))
        _, first = np.unique(block[at], return_index=True)     # ties: the earliest pair
        worst = at[first]
        return index[worst[np.argsort(values[worst], kind="stable")]]

    def _distinct(self, candidates: np.ndarray, take: int) -> np.ndarray:
        """Up to ``take`` of the pairs ``candidates`` (most violated first), greedily in
        order, skipping any within :data:`DISTINCT_COS` of one already taken."""
        candidates = candidates[:CANDIDATES * take]
        if take <= 1 or len(candidates) <= 1:
            return candidates[:take]
        rows = self._rates.rows(candidates)
        unit = rows / np.maximum(np.linalg.norm(rows, axis=1, keepdims=True), 1e-300)
        closest = np.zeros(len(candidates))     # largest |cos| to a taken row
        taken = np.zeros(len(candidates), dtype=bool)
        for _ in range(take):
            free = np.flatnonzero(~taken & (closest <= DISTINCT_COS))
            if not len(free):
                break
            j = free[0]
            taken[j] = True
            np.maximum(closest, np.abs(unit @ unit[j]), out=closest)
        return candidates[taken]

    def _targets(self, targets: np.ndarray) -> np.ndarray:
        f = np.asarray(targets, dtype=np.float64).reshape(-1)
        if len(f) != len(self._f0):
            raise ValueError(f"targets: expected {len(self._f0)} values, got {len(f)}")
        if not np.isfinite(f).all():
            raise ValueError("targets: contains NaN or infinity")
        return f - self._f0

    def _onto_held(self, x: np.ndarray, f: np.ndarray) -> np.ndarray:
        """``x`` moved (least-norm) onto the held handles' targets ``f`` (minus their
        constants): the QP meets them to its tolerance, the pull-back then keeps them,
        as they hold at the origin too."""
        if not self._held.any():
            return x
        return x + self._held_fix @ (f[self._held] - self._F[self._held] @ x)

    def _intervals_hold(self, x: np.ndarray) -> bool:
        d = self._D @ x
        return bool((d >= self.lo).all() and (d <= self.hi).all())

    def _lowest(self, x: np.ndarray, bounds: np.ndarray | None = None) -> float:
        """The smallest rate above the floor over all pairs at ``x``, or -inf when an
        interval is out of range: ``>= 0`` exactly when ``x`` is feasible.  ``bounds``:
        the pairs' block bounds at ``x`` when known."""
        if not (np.isfinite(x).all() and self._intervals_hold(x)):
            return -np.inf
        return self._rates.minimum(x, bounds)

    def _interval_slacks(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The interval constraints' values at the rest times and at ``x``."""
        d = self._D @ x
        return (np.concatenate([self._d0 - self.lo, self.hi - self._d0]),
                np.concatenate([d - self.lo, self.hi - d]))

    def _interval_pull_back(self, x: np.ndarray) -> tuple[np.ndarray, float]:
        """:meth:`_pull_back` for the interval constraints alone."""
        return self._shrink(x, *self._interval_slacks(x))

    def _pull_back(self, x: np.ndarray, low_pairs: tuple[np.ndarray, np.ndarray] | None = None
                   ) -> tuple[np.ndarray, float]:
        """Shrink the step ``x - u`` just enough for every constraint to hold.

        ``low_pairs`` is ``self._rates.below(x)`` when known.  Returns the new times
        ``(n,)`` and the fraction kept.
        """
        index, values = self._rates.below(x) if low_pairs is None else low_pairs
        s0, s1 = self._interval_slacks(x)
        return self._shrink(x, np.concatenate([s0, self._rates.at_origin[index]]),
                            np.concatenate([s1, values]))

    def _shrink(self, x: np.ndarray, s0: np.ndarray, s1: np.ndarray) -> tuple[np.ndarray, float]:
        """Each constraint is affine along the segment from ``u`` to ``x`` and holds at
        ``u`` (values ``s0 > 0``), so ``s(a) = s0 + a (s1 - s0)`` and a violated one
        (``s1 < 0``) holds up to ``a = s0 / (s0 - s1)``."""
        bad = s1 < 0
        if not bad.any():
            return x, 1.0
        # A hair short of the limit, so that rounding cannot tip it over.
        kept = float(np.min(s0[bad] / (s0[bad] - s1[bad]))) * (1 - 1e-9)
        return self.u + kept * (x - self.u), kept

    def _qp_matrices(self):
        """``P`` (upper triangle), ``A`` (CSC) and the bounds of the QP over the working
        set, in the step from the rest times."""
        origin = self._rates.at_origin[self.working]
        # TAIL_MARGIN's margins, at most half of what a row has at the origin, where the
        # QP's step starts and every row must hold.
        lower = np.minimum(self._margins[self.working], 0.5 * np.maximum(origin, 0.0)) - origin
        return (sp.csc_matrix(np.triu(2.0 * self._energy.Q)),
                sp.csc_matrix(np.vstack([self._D, self._F[self._held],
                                         self._rates.rows(self.working)])),
                np.concatenate([self.lo - self._d0, self._held_bound, lower]),
                np.concatenate([self.hi - self._d0, self._held_bound,
                                np.full(len(lower), np.inf)]))

    def _result(self, x: np.ndarray, t0: float, method: str, low: float, pullback: float = 1.0,
                why: str = "", iterations: int = 0, rounds: int = 0, rebuilt: bool = False,
                fallbacks: int = 0, qp_seconds: float = 0.0) -> TemporalResult:
        """``low``: the smallest rate above the floor at ``x`` (``self._rates.minimum``)."""
        ratios = interval_ratios(x[:self.m], self._rest)[self._long]
        return TemporalResult(
            method, int(iterations), int(rounds), len(self.working), bool(rebuilt),
            int(fallbacks), float(pullback), float(ratios.min(initial=np.inf)),
            float(ratios.max(initial=-np.inf)), self._min_rate + float(low),
            float(qp_seconds), time.perf_counter() - t0, not why, why)


class _NormalEquations:
    """``Q u_hat = r0 + B f``: eq. (10) with per-handle weights, factored once.

    ``Q = D^T D + F^T W^2 F + wm^2 G^T G``, ``r0 = D^T h + wm^2 G^T g``, ``B = F^T W^2``.
    ``D^T D`` leaves exactly the common shift free; when no handle or synchronisation
    sees the shift either (their rows sum to zero, e.g. only handles at ``gamma = 0``),
    the rest mean time is added as an exact extra condition, which changes nothing
    else because every other term is blind to the shift.

    ``hard`` marks handles that :meth:`solve` meets exactly, as equality constraints of
    the rest (a KKT system, as libigl's ``min_quad_with_fixed`` treats known values);
    ``Q`` and :meth:`rhs` keep them as weighted terms for the QP, where a handle may
    have to give.  Hard rows that are zero or dependent on the others stay weighted.
    """

    def __init__(self, D, h, F, weights, G, g, wm, u, hard=None):
        n = len(u)
        w2 = weights ** 2
        self.Q = D.T @ D + F.T @ (w2[:, None] * F) + wm ** 2 * (G.T @ G)
        self.r0 = D.T @ h + wm ** 2 * (G.T @ g)
        self.B = F.T * w2
        sums = np.concatenate([weights * F.sum(axis=1), wm * G.sum(axis=1)])
        if np.abs(sums).max(initial=0.0) <= 1e-9:
            self.Q = self.Q + 1.0 / n
            self.r0 = self.r0 + u.mean()
        self.factor = scipy.linalg.cho_factor(self.Q)
        self._kkt = None
        hard = np.zeros(len(F), dtype=bool) if hard is None else np.asarray(hard, dtype=bool)
        hard = hard & (np.abs(F).max(axis=1, initial=0.0) > 0)
        if hard.any() and np.linalg.matrix_rank(F[hard]) == hard.sum():
            soft = ~hard
            Qs = self.Q - F[hard].T @ (w2[hard, None] * F[hard])
            k = int(hard.sum())
            kkt = np.block([[Qs, F[hard].T], [F[hard], np.zeros((k, k))]])
            self._hard, self._soft_B = hard, self.B[:, soft]
            self._kkt = scipy.linalg.lu_factor(kkt)

    def rhs(self, f: np.ndarray) -> np.ndarray:
        return self.r0 + self.B @ f

    def solve(self, f: np.ndarray) -> np.ndarray:
        if self._kkt is None:
            return scipy.linalg.cho_solve(self.factor, self.rhs(f))
        n = len(self.r0)
        rhs = np.concatenate([self.r0 + self._soft_B @ f[~self._hard], f[self._hard]])
        return scipy.linalg.lu_solve(self._kkt, rhs)[:n]
