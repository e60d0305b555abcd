"""The temporal snapback's QP, solved warm across calls: OSQP, with Clarabel for new rows.

The QP is ``min 1/2 x^T P x + q^T x`` subject to ``lower <= A x <= upper``.  Between
calls its linear term ``q`` changes (the drag's targets), and now and then its rows
(a cutting-plane round, other held handles, the other energy): :class:`WarmQP` keeps
the OSQP problem while the rows stay.

A working set met for the first time goes to the interior-point Clarabel: a
cutting-plane round changes the QP's rows, and ADMM (OSQP) started there took
700-2,500 iterations per round at Table 2 row (e) and answered to ``1e-5``, which let
every round find new pairs just beyond the temporal solver's ``ADD_TOLERANCE``.
Clarabel's answer, primal and dual, then warm-starts OSQP for the next call on the
same rows, which is a few iterations when the targets changed little.  OSQP is slow on
degenerate vertices, and time floors active along a stretch of frames are exactly that
(consecutive pairs give nearly parallel rows), so Clarabel also takes over when OSQP
hits ``max_iter``.
"""

from __future__ import annotations

from typing import Callable

import clarabel
import numpy as np
import osqp
import scipy.sparse as sp

_SOLVED = (osqp.SolverStatus.OSQP_SOLVED, osqp.SolverStatus.OSQP_SOLVED_INACCURATE)

#: ``P`` (upper triangle, CSC), ``A`` (CSC), ``lower``, ``upper``.
Matrices = tuple[sp.csc_matrix, sp.csc_matrix, np.ndarray, np.ndarray]


class WarmQP:
    """One QP solved again and again, warm while its rows stay.

    Parameters
    ----------
    max_iter : int
        OSQP's iteration limit per call; beyond it Clarabel solves that call.
    """

    def __init__(self, max_iter: int) -> None:
        self._max_iter = int(max_iter)
        self._solver: osqp.OSQP | None = None
        self._rows: object = None
        self._warm: tuple[np.ndarray, np.ndarray] | None = None  # Clarabel's x, y

    def forget(self) -> None:
        """The rows changed in a way their key does not show: the next call starts anew."""
        self._rows = None

    def solve(self, q: np.ndarray, rows: object, matrices: Callable[[], Matrices],
              stats: dict) -> np.ndarray | None:
        """The minimiser ``x``, or None when neither solver found one.

        Parameters
        ----------
        q : (n,) float64
        rows : hashable
            Names the rows: a call with other ``rows`` than the last sets up anew.
        matrices : callable
            ``matrices()`` gives the QP's :data:`Matrices` (called only when needed).
        stats : dict
            Its ``iterations``, ``qp_seconds`` and ``fallbacks`` are added to, and
            ``rebuilt`` set when the rows were new.
        """
        if self._rows != rows:
            self._solver, self._rows = None, rows
            stats["rebuilt"] = True
        elif self._solver is None:
            self._setup(q, matrices())
        else:
            self._solver.update(q=q)
        if self._solver is not None:
            out = self._solver.solve(raise_error=False)
            stats["iterations"] += out.info.iter
            stats["qp_seconds"] += out.info.solve_time + out.info.setup_time
            if out.info.status_val in _SOLVED and np.isfinite(out.x).all():
                return out.x
            stats["fallbacks"] += 1
        answer = clarabel_qp(q, *matrices(), stats)
        if answer is None:
            self._rows = None               # nothing to warm-start OSQP from
            return None
        self._warm = answer
        if self._solver is not None:
            self._solver.warm_start(x=answer[0], y=answer[1])
        return answer[0]

    def _setup(self, q: np.ndarray, matrices: Matrices) -> None:
        """Build the OSQP problem, warm-started at the last Clarabel answer."""
        P, A, lower, upper = matrices
        # Naming the backend skips OSQP's probing for CUDA and MKL by failed imports,
        # which costs more than a warm solve.
        self._solver = osqp.OSQP(algebra="builtin")
        # Checking termination every 5 iterations, not 25: a warm call is often done
        # in a few.
        self._solver.setup(P, q, A, lower, upper, verbose=False, polishing=True,
                           eps_abs=1e-5, eps_rel=1e-5, max_iter=self._max_iter,
                           check_termination=5)
        self._solver.warm_start(*self._warm)


def clarabel_qp(q: np.ndarray, P: sp.csc_matrix, A: sp.csc_matrix, lower: np.ndarray,
                upper: np.ndarray, stats: dict) -> tuple[np.ndarray, np.ndarray] | None:
    """The QP solved by Clarabel: ``(x, y)`` with OSQP's multipliers ``y`` (one per row
    of ``A``, for a warm start), or None; adds to ``stats`` as :meth:`WarmQP.solve`."""
    A = A.tocsr()
    equal = lower == upper
    finite_lo, finite_hi = np.isfinite(lower) & ~equal, np.isfinite(upper) & ~equal
    # Clarabel's form: A x + s = b, s in the cones; equalities in the zero cone,
    # two-sided rows become two.
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    # Without iterative refinement of its linear solves Clarabel takes as many
    # iterations on these small QPs, each cheaper.
    settings.iterative_refinement_enable = False
    solver = clarabel.DefaultSolver(
        P, q, sp.vstack([A[equal], A[finite_hi], -A[finite_lo]], format="csc"),
        np.concatenate([upper[equal], upper[finite_hi], -lower[finite_lo]]),
        [clarabel.ZeroConeT(int(equal.sum())),
         clarabel.NonnegativeConeT(int(finite_hi.sum() + finite_lo.sum()))], settings)
    solution = solver.solve()
    stats["iterations"] += solution.iterations
    stats["qp_seconds"] += solution.solve_time
    x = np.array(solution.x)
    solved = (clarabel.SolverStatus.Solved, clarabel.SolverStatus.AlmostSolved)
    if solution.status not in solved or not np.isfinite(x).all():
        return None
    # OSQP's multipliers: P x + q + A^T y = 0 (Clarabel's P x + q + A_c^T z = 0 with
    # the lower rows negated).
    z = np.array(solution.z)
    y = np.zeros(len(lower))
    k_eq, k_hi = int(equal.sum()), int(finite_hi.sum())
    y[equal] = z[:k_eq]
    y[finite_hi] += z[k_eq:k_eq + k_hi]
    y[finite_lo] -= z[k_eq + k_hi:]
    return x, y
