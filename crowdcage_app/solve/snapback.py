"""Spatial snapback (section 5.1 of the paper, eq. 8 and 9).

On release the dragged cage boundary is pulled back so that every bounded edge keeps
its length ratio to the rest shape in ``[tau_min, tau_max]``:

    minimise   E(x) = x^T H x + g^T x + c                                   (8a)
    subject to tau_min <= |v_i - v_j| / |v0_i - v0_j| <= tau_max  per edge   (8b)

``x = V.reshape(-1)`` orders the boundary coordinates ``[x0, y0, x1, y1, ...]``.  The
drag energy ``(H, g, c)`` comes from the ARAP solver with the active handle's weight
already reduced; this module only sees arrays.

Two solvers:

* :func:`snapback` -- the production method.  Nothing to do when the start is within
  range; the unconstrained minimiser when that is within range.  Otherwise a local
  method, twice: first on the convex relaxation (disks ``|d_e| <= tau_max L_e``, no
  lower bounds), whose solution is the global optimum if it happens to respect the
  lower bounds, then, from there, on the real annuli.  The local method is ADMM on
  the splitting ``d = D x`` (edge vectors): each edge vector is projected exactly onto
  its annulus ``[tau_min L, tau_max L]`` (nonconvex, closed form) and the x-step is a
  solve with the Cholesky factor of ``2H + rho D^T D + sigma I``, refactored only when
  rho changes.  Once ADMM's residual is below 1e-3 its active edges go to an
  active-set Newton polish on the KKT system, which puts them exactly on their
  bound (ratios inside the range to rounding) and the objective to ~1e-12; if the
  polish finds no KKT point, ADMM goes on and hands over again a decade later.
* :func:`snapback_sdp` -- the reference: the SDP relaxation of eq. (9) in cvxpy with
  the lifted matrix ``[[X, x], [x^T, 1]] >= 0`` and ``Tr(X S_e)`` bounds, solved with
  Clarabel.  Its optimum is a lower bound on eq. (8); when the rounded point attains
  it, the relaxation is tight and the point is the global optimum.  Dense, so only
  for small cages (m <= ~12) in tests: at m = 40 (an 81 x 81 lifted matrix) it took
  17 s here.

Why this method (measured on 518 constrained problems, m = 4..11, ARAP-like and
random dense energies, against the SDP): the relaxation was tight in 497, and there
the fast method matched it to 1e-9 relative in every case; without the convex first
stage one case stopped in a local optimum 9% worse.  At m = 40 it takes a few ms
(``python tests/test_snapback.py``).  The relaxation itself cannot be decomposed
over the cliques of the cage graph as it stands: ``H`` is dense (the MVC couple all
vertices), so ``Tr(X H)`` touches every entry of the lifted matrix.

Failure: :func:`snapback` never returns NaN and never returns a boundary outside the
range.  When it cannot deliver one (no convergence, a non-finite iterate, the time
budget exceeded) it raises :class:`SnapbackError`, which carries the result record;
the caller keeps the dragged boundary.  Bad inputs raise ``ValueError``.
"""

from __future__ import annotations

import itertools
import math
import time
import warnings
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import scipy.linalg
from scipy.linalg.lapack import dpotrs as _potrs


# Returned edge ratios are inside [tau_min, tau_max] up to this relative slack.
RATIO_TOL = 1e-6
# ADMM raises rho for good when its residuals have not halved over this many iterations.
_STALL = 50
# ADMM residual at which the Newton polish is first tried (then at every decade below).
_HANDOVER = 1e-3


class SnapbackError(RuntimeError):
    """Snapback could not produce a boundary within range; ``result`` says why."""

    def __init__(self, message: str, result: "SnapbackResult") -> None:
        super().__init__(message)
        self.result = result


@dataclass(frozen=True)
class SnapbackResult:
    """What a snapback solve did.

    Attributes
    ----------
    objective : float
        ``E(x)`` of the returned boundary.
    ratio_min, ratio_max : float
        Extreme edge-length ratios of the returned boundary.
    iterations : int
        ADMM iterations plus Newton steps (0 when nothing had to be solved).
    method : str
        ``"unchanged"`` (the start is within range), ``"unconstrained"`` (the
        unconstrained minimiser is), ``"convex"`` (the solution of the convex
        relaxation is: a global optimum), ``"admm"`` (the nonconvex stage) or ``"sdp"``.
    seconds : float
        Wall time of the call.
    success : bool
        False only inside a :class:`SnapbackError`.
    message : str
        Why it failed, or notes (``"sdp"``: whether the relaxation was tight).
    lower_bound : float or None
        ``"sdp"`` only: the relaxation's optimum, a lower bound on eq. (8).
    tight : bool or None
        ``"sdp"`` only: the extracted point is feasible and attains the lower bound.
    """

    objective: float
    ratio_min: float
    ratio_max: float
    iterations: int
    method: str
    seconds: float
    success: bool
    message: str = ""
    lower_bound: float | None = None
    tight: bool | None = None


def polygon_edges(m: int) -> np.ndarray:
    """Edges ``(i, i + 1 mod m)`` of a closed polygon, ``(m, 2)`` int64."""
    i = np.arange(m, dtype=np.int64)
    return np.stack([i, (i + 1) % m], axis=1)


def edge_ratios(boundary: np.ndarray, rest: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Length ratios ``|v_i - v_j| / |v0_i - v0_j|``.

    Parameters
    ----------
    boundary, rest : (m, 2) float64
        Deformed and rest vertex positions.
    edges : (e, 2) int64

    Returns
    -------
    (e,) float64
    """
    d = boundary[edges[:, 0]] - boundary[edges[:, 1]]
    d0 = rest[edges[:, 0]] - rest[edges[:, 1]]
    return np.hypot(d[:, 0], d[:, 1]) / np.hypot(d0[:, 0], d0[:, 1])


def energy(H: np.ndarray, g: np.ndarray, c: float, boundary: np.ndarray) -> float:
    """``x^T H x + g^T x + c`` with ``x = boundary.reshape(-1)``; ``boundary`` is (m, 2)."""
    x = np.reshape(boundary, -1)
    return float(x @ H @ x + g @ x + c)


def snapback(H: np.ndarray, g: np.ndarray, rest: np.ndarray, start: np.ndarray,
             c: float = 0.0, edges: np.ndarray | None = None,
             tau: tuple[float, float] = (0.5, 2.0), *, max_iter: int = 5000,
             time_budget: float = 0.25,
             rho: float | None = None) -> tuple[np.ndarray, SnapbackResult]:
    """Snap a dragged boundary back into the edge-ratio range (eq. 8), fast.

    Parameters
    ----------
    H : (2m, 2m) float64
        Symmetric positive semi-definite quadratic part of the energy.
    g : (2m,) float64
        Linear part.
    rest : (m, 2) float64
        Rest boundary; every bounded edge must have non-zero rest length.
    start : (m, 2) float64
        The dragged boundary: returned as is when within range, else the warm start.
    c : float
        Constant part (only reported in ``objective``).
    edges : (e, 2) int64, optional
        Vertex pairs to bound; default the polygon edges :func:`polygon_edges`.
    tau : (float, float)
        ``(tau_min, tau_max)`` with ``0 <= tau_min <= 1 <= tau_max``.
    max_iter : int
        ADMM iterations at most, per stage.
    time_budget : float
        Seconds; exceeding it raises :class:`SnapbackError`.
    rho : float, optional
        Initial ADMM penalty; default the ratio of the traces of ``2H`` and ``D^T D``.

    Returns
    -------
    boundary : (m, 2) float64
        Every edge ratio inside ``[tau_min, tau_max]`` up to :data:`RATIO_TOL`.
    result : SnapbackResult

    Raises
    ------
    SnapbackError
        No boundary within range was found in ``max_iter`` iterations or
        ``time_budget`` seconds, or an iterate was not finite.  ``start`` is then the
        boundary to keep; ``error.result`` describes it.
    """
    t0 = time.perf_counter()
    p = _problem(H, g, rest, start, edges, tau)
    x0 = p.start.reshape(-1)

    def result(x: np.ndarray, iterations: int, method: str, why: str = "") -> SnapbackResult:
        r = edge_ratios(x.reshape(-1, 2), p.rest, p.edges)
        return SnapbackResult(energy(p.H, p.g, c, x), float(r.min()), float(r.max()),
                              iterations, method, time.perf_counter() - t0, not why, why)

    if p.feasible(x0):
        return p.start.copy(), result(x0, 0, "unchanged")
    x = _unconstrained(p.H2, p.g, x0)
    if p.feasible(x):
        return x.reshape(-1, 2), result(x, 0, "unconstrained")
    deadline = t0 + time_budget
    # Stage 1, the convex relaxation: disks |d_e| <= hi_e instead of annuli.  Its
    # minimiser, if within range, is the global optimum of eq. (8); otherwise it is a
    # start for stage 2 that has already settled the stretched edges, which steers the
    # nonconvex stage to the global optimum more often than the dragged start does.
    x, iterations = _local(p._replace(lo=np.zeros_like(p.lo)), x0, max_iter, deadline, rho)
    if x is not None and p.feasible(x):
        return x.reshape(-1, 2), result(x, iterations, "convex")
    x, more = _local(p, x0 if x is None else x, max_iter, deadline, rho)
    iterations += more
    if x is None:
        why = (f"no KKT point within range after {iterations} iterations "
               f"({time.perf_counter() - t0:.3g} s, budget {time_budget:g} s)")
        raise SnapbackError(f"spatial snapback failed: {why}", result(x0, iterations, "admm", why))
    return x.reshape(-1, 2), result(x, iterations, "admm")


def snapback_sdp(H: np.ndarray, g: np.ndarray, rest: np.ndarray, c: float = 0.0,
                 edges: np.ndarray | None = None, tau: tuple[float, float] = (0.5, 2.0),
                 solver: str = "CLARABEL") -> tuple[np.ndarray, SnapbackResult]:
    """Reference snapback: the SDP relaxation of eq. (9), dense, in cvxpy.

    Minimises ``Tr(X H) + g^T x + c`` subject to ``lo_e^2 <= Tr(X S_e) <= hi_e^2`` and
    ``[[X, x], [x^T, 1]] >= 0``, where ``x^T S_e x = |v_i - v_j|^2`` and
    ``lo_e, hi_e = tau L_e``.  The point is ``x``, the lifted matrix's last column,
    rounded: the local method of :func:`snapback` started there.  If the rounded
    point attains the relaxation's optimum, the relaxation is tight and the point is
    the global optimum of eq. (8).

    Parameters
    ----------
    H, g, rest, c, edges, tau
        As in :func:`snapback`.
    solver : str
        A cvxpy SDP solver, ``"CLARABEL"`` or ``"SCS"``.

    Returns
    -------
    boundary : (m, 2) float64
    result : SnapbackResult
        ``lower_bound`` is the SDP optimum and ``tight`` whether the returned point
        attains it (relative gap below 1e-6).  ``success`` is False when rounding found
        no point within range.

    Raises
    ------
    SnapbackError
        The solver did not report an optimal solution.
    """
    import cvxpy as cp  # only the reference needs it, and it takes a second to import

    t0 = time.perf_counter()
    p = _problem(H, g, rest, rest, edges, tau)
    n = len(p.g)
    Z = cp.Variable((n + 1, n + 1), PSD=True)
    X, x = Z[:n, :n], Z[:n, n]
    i, j = 2 * p.edges[:, 0], 2 * p.edges[:, 1]
    # Tr(X S_e) = |v_i - v_j|^2 lifted: X_ii + X_jj - 2 X_ij in both coordinates.
    length2 = sum(X[a, a] + X[b, b] - 2 * X[a, b] for a, b in ((i, j), (i + 1, j + 1)))
    problem = cp.Problem(cp.Minimize(cp.trace(0.5 * p.H2 @ X) + p.g @ x + c),
                         [Z[n, n] == 1, length2 >= p.lo ** 2, length2 <= p.hi ** 2])
    problem.solve(solver=solver)
    iterations = int(problem.solver_stats.num_iters or 0)
    if problem.status != cp.OPTIMAL or x.value is None:
        why = f"SDP solver {solver}: {problem.status}"
        raise SnapbackError(why, SnapbackResult(np.inf, np.nan, np.nan, iterations, "sdp",
                                                time.perf_counter() - t0, False, why))
    bound = float(problem.value)
    xv = np.array(x.value)
    # Rounding: the relaxation's point is only as accurate as the interior-point
    # solver (~1e-7 in the ratios) and, if the relaxation is not tight, not even within
    # range; the local method of snapback() started there makes it exact.
    rounded, steps = _local(p, xv, 5000, np.inf, None)
    ok = rounded is not None
    if ok:
        xv = rounded
    objective = energy(p.H, p.g, c, xv)
    # A point within range at the lower bound is a global optimum.
    tight = ok and objective - bound <= 1e-6 * max(abs(bound), 1.0)
    r = edge_ratios(xv.reshape(-1, 2), p.rest, p.edges)
    return xv.reshape(-1, 2), SnapbackResult(
        objective, float(r.min()), float(r.max()), iterations + steps, "sdp",
        time.perf_counter() - t0, ok,
        "tight" if tight else "not tight: rounded" if ok else "not tight: rounding failed",
        bound, tight)


# -- internals -----------------------------------------------------------------------

class _Problem(NamedTuple):
    """Validated data of one snapback; lengths bounds are per edge."""

    H: np.ndarray          # (2m, 2m)
    H2: np.ndarray         # (2m, 2m) H + H^T: the Hessian of x^T H x
    g: np.ndarray          # (2m,)
    rest: np.ndarray       # (m, 2)
    start: np.ndarray      # (m, 2)
    edges: np.ndarray      # (e, 2)
    D: np.ndarray          # (2e, 2m) edge vectors: (D x).reshape(e, 2)
    rest_dir: np.ndarray   # (e, 2) unit rest edge vectors
    lo: np.ndarray         # (e,) tau_min L_e
    hi: np.ndarray         # (e,) tau_max L_e

    def lengths(self, x: np.ndarray) -> np.ndarray:
        d = (self.D @ x).reshape(-1, 2)
        return np.hypot(d[:, 0], d[:, 1])

    def feasible(self, x: np.ndarray) -> bool:
        r = self.lengths(x)
        return bool(np.isfinite(x).all() and (r >= self.lo * (1 - RATIO_TOL)).all()
                    and (r <= self.hi * (1 + RATIO_TOL)).all())


def _problem(H, g, rest, start, edges, tau) -> _Problem:
    """Check the inputs of :func:`snapback` (``ValueError`` naming the culprit)."""
    rest = np.asarray(rest, dtype=np.float64)
    start = np.asarray(start, dtype=np.float64)
    if rest.ndim != 2 or rest.shape[1] != 2 or len(rest) < 2:
        raise ValueError(f"rest: expected shape (m, 2) with m >= 2, got {rest.shape}")
    m = len(rest)
    if start.shape != rest.shape:
        raise ValueError(f"start: expected shape {rest.shape}, got {start.shape}")
    H = np.asarray(H, dtype=np.float64)
    g = np.asarray(g, dtype=np.float64)
    if H.shape != (2 * m, 2 * m):
        raise ValueError(f"H: expected shape {(2 * m, 2 * m)}, got {H.shape}")
    if g.shape != (2 * m,):
        raise ValueError(f"g: expected shape {(2 * m,)}, got {g.shape}")
    for name, a in (("H", H), ("g", g), ("rest", rest), ("start", start)):
        if not np.isfinite(a).all():
            raise ValueError(f"{name}: contains NaN or infinity")
    edges = polygon_edges(m) if edges is None else np.asarray(edges, dtype=np.int64)
    if edges.ndim != 2 or edges.shape[1] != 2 or len(edges) == 0:
        raise ValueError(f"edges: expected shape (e, 2) with e >= 1, got {edges.shape}")
    if edges.min() < 0 or edges.max() >= m:
        raise ValueError(f"edges: vertex index out of range 0..{m - 1}")
    tau_min, tau_max = map(float, tau)
    if not 0.0 <= tau_min <= 1.0 <= tau_max:
        raise ValueError(f"tau: need 0 <= tau_min <= 1 <= tau_max, got {tau}")
    d0 = rest[edges[:, 0]] - rest[edges[:, 1]]
    length = np.hypot(d0[:, 0], d0[:, 1])
    if not (length > 0).all():
        bad = int(np.flatnonzero(~(length > 0))[0])
        raise ValueError(f"edges: edge {bad} {tuple(edges[bad])} has zero rest length")
    e = len(edges)
    D = np.zeros((2 * e, 2 * m))
    rows = np.arange(2 * e).reshape(e, 2)
    for k in range(2):
        D[rows[:, k], 2 * edges[:, 0] + k] += 1.0
        D[rows[:, k], 2 * edges[:, 1] + k] -= 1.0
    return _Problem(H, H + H.T, g, rest, start, edges, D, d0 / length[:, None],
                    tau_min * length, tau_max * length)


def _unconstrained(H2: np.ndarray, g: np.ndarray, x0: np.ndarray) -> np.ndarray:
    """Minimiser of the energy; with a singular ``H`` the one nearest ``x0``."""
    try:
        chol = scipy.linalg.cholesky(H2, check_finite=False)
        pivots = np.abs(np.diag(chol))
        # A tiny pivot means H is singular up to rounding (no handle pins the
        # translation); solving through it would add a huge arbitrary translation.
        if pivots.min() > 1e-7 * pivots.max():
            return _potrs(chol, -g)[0]
    except np.linalg.LinAlgError:
        pass
    return x0 + scipy.linalg.lstsq(H2, -g - H2 @ x0)[0]


def _laplacian(edges: np.ndarray, weights: np.ndarray, m: int) -> np.ndarray:
    """``sum_e w_e D_e^T D_e (2m, 2m)``: the weighted graph Laplacian on both coordinates.

    Scattered rather than formed as a matrix product: small matrix products go to
    threaded BLAS, whose thread wake-ups were measured at milliseconds per call here
    under load, more than the whole solve.
    """
    L = np.zeros((2 * m, 2 * m))
    i, j = 2 * edges[:, 0], 2 * edges[:, 1]
    for k in range(2):
        for a, b, sign in ((i, i, 1), (j, j, 1), (i, j, -1), (j, i, -1)):
            np.add.at(L, (a + k, b + k), sign * weights)
    return L


def _project(p: _Problem, w: np.ndarray) -> np.ndarray:
    """Each row of ``w (e, 2)`` projected onto its annulus ``lo <= |d| <= hi``."""
    r = np.sqrt(np.einsum("ij,ij->i", w, w))
    if r.min() > 0:
        return w * (np.clip(r, p.lo, p.hi) / r)[:, None]
    # A collapsed edge has no direction; take the rest edge's.
    out = w * (np.clip(r, p.lo, p.hi) / np.where(r > 0, r, 1.0))[:, None]
    flat = r == 0
    out[flat] = p.rest_dir[flat] * p.lo[flat, None]
    return out


def _norm(v: np.ndarray) -> float:
    # np.linalg.norm costs more in overhead than the 80-entry dot product itself.
    return math.sqrt(v @ v)


def _local(p: _Problem, x0: np.ndarray, max_iter: int, deadline: float,
           rho: float | None) -> tuple[np.ndarray | None, int]:
    """ADMM from ``x0`` with the Newton polish: ``(x, iterations)``, ``x = None`` on failure.

    The polish needs ADMM's active set, not a converged ADMM, so it is tried each time
    the residual drops another decade below ``_HANDOVER``; the first try usually
    succeeds (an ill-conditioned energy can take ADMM thousands of iterations from
    1e-3 to 1e-4, the polish a few Newton steps).
    """
    steps, handover = 0, _HANDOVER
    for it, x, z, u, rho_now, res in _admm(p, x0, rho):
        if res <= handover:
            # rho u_e = 2 lam_e d_e at a KKT point (the gradient of |d_e|^2 is 2 d_e).
            lam = rho_now * np.einsum("ij,ij->i", u, z) / (
                2 * np.maximum(np.einsum("ij,ij->i", z, z), 1e-300))
            polished, more = _polish(p, x, z, lam, deadline)
            steps += more
            if polished is not None:
                return polished, it + steps
            handover = res / 10
        if it >= max_iter or time.perf_counter() > deadline:
            return None, it + steps
    return None, steps   # ADMM diverged


def _admm(p: _Problem, x0: np.ndarray, rho: float | None):
    """ADMM on ``min E(x) s.t. D x = z, z in annuli``, as a generator.

    Yields ``(iteration, x (2m,), z (e, 2), u (e, 2), rho, residual)`` after every
    iteration: ``z`` the projected edge vectors, ``u`` the scaled duals, ``residual``
    the larger of the relative primal and dual residuals.  Stops if an iterate is not
    finite.

    The x-step carries a proximal term ``sigma |x - x_k|^2`` so that it is well posed
    when ``H`` leaves the translation free (``D^T D`` does too); it vanishes at a fixed
    point, so the solution is unchanged, and it keeps a free translation where it is.
    ``rho`` follows residual balancing; since the annulus is not convex, ADMM can
    also settle into a cycle with small rho, so when the residuals stall over
    ``_STALL`` iterations rho is raised for good (nonconvex ADMM converges for rho
    large enough).
    """
    D, H2, g = p.D, p.H2, p.g
    n = len(x0)
    DtD = _laplacian(p.edges, np.ones(len(p.edges)), n // 2)
    rho = float(rho or max(np.trace(H2) / np.trace(DtD), 1e-12))
    z = _project(p, (D @ x0).reshape(-1, 2)).reshape(-1)
    u = np.zeros_like(z)
    x, refactor = x0, True
    rho_floor, res_before = 0.0, np.inf
    gradient_scale = max(_norm(g), 1e-300)
    for it in itertools.count(1):
        if refactor:
            K = H2 + rho * DtD
            sigma = 1e-6 * np.trace(K) / n
            K[np.diag_indices(n)] += sigma
            chol = scipy.linalg.cholesky(K, check_finite=False)
            refactor = False
        x = _potrs(chol, rho * (D.T @ (z - u)) + sigma * x - g)[0]
        Dx = D @ x
        z_old = z
        z = _project(p, (Dx + u).reshape(-1, 2)).reshape(-1)
        u += Dx - z
        if not np.isfinite(u).all():
            return
        # Relative residuals; the dual one against the gradient's scale, which stays
        # meaningful when no constraint is active (u = 0).
        r_prim = _norm(Dx - z) / max(_norm(Dx), _norm(z))
        r_dual = rho * _norm(D.T @ (z - z_old)) / max(rho * _norm(D.T @ u), _norm(H2 @ x),
                                                     gradient_scale)
        yield it, x, z.reshape(-1, 2), u.reshape(-1, 2), rho, max(r_prim, r_dual)
        if it % 10 == 0:
            if it % _STALL == 0:
                res = max(r_prim, r_dual)
                if res > 0.5 * res_before:
                    rho_floor = rho = 4 * rho
                    u, refactor = u / 4, True
                res_before = res
            if r_prim > 10 * r_dual:
                rho, u, refactor = 2 * rho, u / 2, True
            elif r_dual > 10 * r_prim and rho / 2 >= rho_floor:
                rho, u, refactor = rho / 2, u * 2, True


def _polish(p: _Problem, x: np.ndarray, z: np.ndarray, lam: np.ndarray, deadline: float,
            max_rounds: int = 20, max_newton: int = 20) -> tuple[np.ndarray | None, int]:
    """Active-set Newton on the KKT system of ``min E s.t. |d_e|^2 = b_e^2`` (e active).

    The active set starts as the edges whose ADMM edge vector ``z (e, 2)`` sits on a
    bound; after each Newton solve an edge whose multiplier has the wrong sign (a lower
    bound pulling outwards or an upper bound pushing inwards) is released and edges
    out of range are added, until the point is a KKT point of eq. (8).  There is no
    line search: it starts where ADMM converged, and a Newton run that does not
    converge counts as failure.

    Returns ``(x, steps)``, ``x = None`` when no KKT point within range was reached.
    """
    n = len(x)
    sigma = 1e-9 * np.trace(p.H2) / n
    rz = np.hypot(z[:, 0], z[:, 1])
    upper = rz >= p.hi * (1 - 1e-9)
    # A zero lower bound is never active: |d|^2 = 0 has no gradient.
    lower = (rz <= p.lo * (1 + 1e-9)) & (p.lo > 0) & ~upper
    steps = 0
    for _ in range(max_rounds):
        act = np.flatnonzero(upper | lower)
        a = len(act)
        bound2 = np.where(upper, p.hi, p.lo)[act] ** 2
        Da = p.D.reshape(-1, 2, n)[act].reshape(2 * a, n)
        mult = lam[act]
        for newton in range(max_newton + 1):
            d = Da @ x
            # Jacobian of |d_e|^2 = d_e . d_e: rows 2 d_e^T D_e.
            J = 2 * (Da * d[:, None]).reshape(a, 2, n).sum(axis=1)
            gradient = p.H2 @ x + p.g
            violation = (d * d).reshape(a, 2).sum(axis=1) - bound2
            # Converged on the KKT residual; the step itself does not shrink below
            # rounding divided by sigma in the directions only sigma pins.
            if (_norm(gradient + J.T @ mult) <= 1e-10 * max(_norm(gradient), _norm(p.g))
                    and np.all(np.abs(violation) <= 1e-12 * bound2)):
                break
            if newton == max_newton or time.perf_counter() > deadline:
                return None, steps
            steps += 1
            # Hessian of the Lagrangian: 2H plus the Laplacian of edge weights 2 lam_e,
            # plus the proximal sigma I of the ADMM x-step, so that a free translation
            # stays where it is instead of making the system singular.
            W = p.H2 + _laplacian(p.edges[act], 2 * mult, n // 2)
            W[np.diag_indices(n)] += sigma
            # Newton for the step and the new multipliers at once:
            #   W dx + J^T lam_new = -(2 H x + g)
            #   J dx               = -(|d|^2 - bound^2)
            kkt = np.block([[W, J.T], [J, np.zeros((a, a))]])
            step = _solve_kkt(kkt, -np.concatenate([gradient, violation]))
            if not np.isfinite(step).all():
                return None, steps
            x, mult = x + step[:n], step[n:]
        lam = np.zeros(len(p.edges))
        lam[act] = mult
        r = p.lengths(x)
        scale = 1e-9 * np.abs(lam).max(initial=0.0)
        wrong = (upper & (lam < -scale)) | (lower & (lam > scale))
        out_hi, out_lo = r > p.hi * (1 + RATIO_TOL), r < p.lo * (1 - RATIO_TOL)
        if not (wrong.any() or out_hi.any() or out_lo.any()):
            return x, steps
        # Release the worst wrong-signed bound (one at a time, as in active-set QP) and
        # take on every violated one.
        if wrong.any():
            worst = np.flatnonzero(wrong)[np.argmax(np.abs(lam[wrong]))]
            upper[worst] = lower[worst] = False
        upper |= out_hi
        lower |= out_lo & ~upper
    return None, steps


def _solve_kkt(kkt: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Solve the symmetric KKT system; least squares where it is singular.

    Dependent constraint gradients (two active edges of a collinear triple) make it
    singular; the minimum-norm solution then splits their multipliers.
    """
    with warnings.catch_warnings():
        warnings.simplefilter("error", scipy.linalg.LinAlgWarning)
        try:
            return scipy.linalg.solve(kkt, rhs, assume_a="sym")
        except (np.linalg.LinAlgError, scipy.linalg.LinAlgWarning):
            return scipy.linalg.lstsq(kkt, rhs)[0]
