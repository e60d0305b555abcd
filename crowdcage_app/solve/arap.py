"""The spatial cage solver of section 5.1: eq. (5) with the ARAP energy of eq. (6).

Minimises

    E_D + wc^2 E_C + wm^2 E_M + wb^2 E_B                                     (5)

over the unknown cage vertices ``X (u, 2)`` by alternating least squares [Sorkine and
Alexa 2007]: a local step fits one rotation per triangle (closed form in 2D), a global
step solves one linear system.  Everything works on the flattened unknowns
``x = X.reshape(-1) = [x0, y0, x1, y1, ...]``, because the motion constraints couple the
two coordinates through the 90-degree rotation in eq. (1).

Unknowns.  The mesh vertices (``n``, the ``m`` boundary vertices first) are
``basis @ X``.  Two bases go through the same code:

- full: ``basis = I_n`` (:func:`full_basis`), all mesh vertices unknown, sparse storage
  and a sparse LU factorisation;
- reduced: ``basis = [I_m; Lambda]`` (:func:`reduced_basis`), only the boundary unknown,
  interior vertices follow by their MVC; dense ``2m x 2m`` Cholesky, as in the paper.

Either way the first ``u`` rows of the basis are the identity, so the rest unknowns are
``vertices[:u]``.

Energies in the flattened unknowns.  With ``Z`` the map from unknowns to the edge
vectors of every triangle (three rows per triangle, weight ``w_e = cot`` of the angle
opposite the edge, rest vector ``d_e``) and triangle rotations ``(cos_t, sin_t)``,

    E_D = x^T kron(Z^T W Z, I2) x - 2 (K_rot @ [cos; sin]) . x + sum_e w_e |d_e|^2,

where ``K_rot = kron(Z, I2)^T W [d_e | R d_e]``, ``(2u, 2t)``.  The same matrix gives the
local step: ``K_rot^T x`` are, per triangle, ``sum w_e d_e . z_e`` and
``sum w_e (R d_e) . z_e`` of the deformed edges ``z_e``, and the best rotation has
``(cos, sin)`` proportional to them.  One iteration is therefore two small matrix-vector
products, a normalisation and one triangular solve pair.

The system matrix depends on the handles (rows of ``E_C``), not on their targets, so it
is factorised when the handles change and every drag frame only builds a right-hand
side.  ``E_B`` (eq. 7) takes its targets from the previous iterate ``p_bar``, so the first
iteration of an optimisation (from the rest cage or from an explicit ``initial``) runs
without it, as in the paper.  A solve warm-started from the last result continues the
previous optimisation: that result is its previous iterate, and ``E_B`` is on from the
first iteration.  (Switching ``E_B`` off at every drag frame would pull each frame away
from the energy's minimum, so a still mouse would never converge.)  Its matrix is
constant too: two factorisations, without and with it.

Singular systems.  ``E_D``, ``E_M`` and ``E_B`` only see differences of points, so without
a handle the system has the translations as null space.  Rather than regularise (which
would make the result depend on an arbitrary anchor), the solver requires at least one
handle and checks the factorisation: a numerically singular system (handles that do not
touch the cage, degenerate triangles) raises :class:`SolveError`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg.lapack as lapack
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .cage_terms import AffinePoints, DistancePairs, LinearTerm

WC, WM, WB = 100.0, 20.0, 20.0   # weights of eq. (5) as in the paper
_PAIR_BLOCK = 2048   # E_B pairs per block: their rows (655 KB for 40 unknowns) stay in cache
# A pivot of the factorisation below this fraction of the largest diagonal entry means
# a null space up to rounding (a translation without handles gives ~1e-16).
_SINGULAR = 1e-12


class SolveError(RuntimeError):
    """The cage system cannot be solved (no handle, singular, NaN input or output)."""


def reduced_basis(interior_mvc: np.ndarray) -> np.ndarray:
    """``[I_m; Lambda]``: boundary vertices unknown, interior vertices by their MVC.

    Parameters
    ----------
    interior_mvc : (n - m, m) float64
        MVC of the interior mesh vertices w.r.t. the boundary polygon.

    Returns
    -------
    (n, m) float64
    """
    m = interior_mvc.shape[1]
    return np.vstack([np.eye(m), interior_mvc])


def full_basis(n: int) -> sp.csr_matrix:
    """``I_n`` as a sparse matrix: every mesh vertex unknown."""
    return sp.identity(n, format="csr")


def vertex_handles(basis: np.ndarray | sp.spmatrix, indices: np.ndarray) -> AffinePoints:
    """Handles on mesh vertices ``indices (h,)``: their basis rows, no offset."""
    rows = basis[np.asarray(indices)]
    rows = rows.toarray() if sp.issparse(rows) else np.asarray(rows, dtype=np.float64)
    return AffinePoints(rows, np.zeros((len(rows), 2)))


def cotangent_weights(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Per-triangle edge weights of eq. (6).

    Parameters
    ----------
    vertices : (n, 2) float64
    triangles : (t, 3) int64

    Returns
    -------
    (t, 3) float64
        Entry ``[t, k]`` weights the edge ``(triangles[t, k], triangles[t, k + 1])``: the
        cotangent of the angle at ``triangles[t, k + 2]``.
    """
    p = vertices[triangles]                       # (t, 3, 2)
    a = p - np.roll(p, 1, axis=1)                 # corner k+2 -> vertex k, for edge k
    b = np.roll(p, -1, axis=1) - np.roll(p, 1, axis=1)
    dot = np.einsum("tki,tki->tk", a, b)
    cross = np.abs(a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0])
    if not (cross > 0).all():
        raise SolveError("cage mesh has a degenerate (zero-area) triangle")
    return dot / cross


@dataclass(frozen=True)
class SolveResult:
    """Outcome of :meth:`CageSolver.solve`.

    Attributes
    ----------
    unknowns : (u, 2) float64
        The deformed unknown vertices (a copy).
    iterations : int
        Local-global iterations run.
    converged : bool
        The last iteration, with the full energy (``E_B`` included if there is one),
        moved no unknown by more than ``tol`` times the rest cage's diagonal.
    step : float
        That largest move of the last iteration, relative to the diagonal.
    """

    unknowns: np.ndarray
    iterations: int
    converged: bool
    step: float


class _Factor:
    """A factorised symmetric positive definite system: dense Cholesky or sparse LU."""

    def __init__(self, matrix: np.ndarray | sp.spmatrix) -> None:
        scale = float(matrix.diagonal().max())
        if sp.issparse(matrix):
            try:
                # Symmetric mode: diagonal pivots, an ordering of A + A^T.
                self._lu = spla.splu(matrix.tocsc(), permc_spec="MMD_AT_PLUS_A",
                                     diag_pivot_thresh=0.0, options={"SymmetricMode": True})
            except RuntimeError as exc:    # SuperLU: "Factor is exactly singular"
                raise SolveError(f"cage system is singular ({exc})") from None
            pivots = np.abs(self._lu.U.diagonal())
            self.solve = self._lu.solve
        else:
            self._chol, info = lapack.dpotrf(matrix, lower=1, clean=1)
            if info != 0:
                raise SolveError("cage system is singular (not positive definite)")
            pivots = np.diag(self._chol) ** 2
            self.solve = self._solve_dense
        if not pivots.min() > _SINGULAR * scale:
            raise SolveError("cage system is singular: the handles do not fix the cage "
                             "(at least one handle that moves a cage vertex is needed)")

    def _solve_dense(self, rhs: np.ndarray) -> np.ndarray:
        return lapack.dpotrs(self._chol, rhs, lower=1)[0]


class CageSolver:
    """Precomputed cage deformation: factorise once per handle set, solve per drag frame.

    Parameters
    ----------
    vertices : (n, 2) float64
        Rest mesh, the ``m`` boundary vertices first.
    triangles : (t, 3) int64
    basis : (n, u) float64 array, or sparse matrix
        Mesh vertices as ``basis @ X``; its first ``u`` rows must be ``I_u``
        (:func:`reduced_basis`, :func:`full_basis`).  A sparse basis gives sparse
        matrices and a sparse factorisation, a dense one dense matrices.
    handles : AffinePoints, h points, h >= 1
        User constraints ``E_C``: handle ``k`` is the point ``rows[k] @ X + offsets[k]``
        (a vertex: :func:`vertex_handles`; an interior point or a path point:
        :func:`crowdcage_app.solve.cage_terms.enclosed_points`).  Pins are handles whose
        target is their rest position.
    handle_weights : (h,) float64, optional
        Weight of each handle in place of ``wc`` (the squared weight enters the energy).
    motion : LinearTerm, optional
        ``E_M`` rows (:func:`crowdcage_app.solve.cage_terms.interaction_terms`).
    distance : DistancePairs, optional
        ``E_B`` pairs, active from the second iteration of an optimisation (see
        :meth:`solve`).
    wc, wm, wb : float
        Weights of eq. (5).

    Attributes
    ----------
    rest : (u, 2) float64
        The rest unknowns, ``vertices[:u]``.
    factorizations : int
        Factorisations so far (two per :meth:`set_handles` with ``E_B``, else one).
    """

    def __init__(self, vertices: np.ndarray, triangles: np.ndarray,
                 basis: np.ndarray | sp.spmatrix, handles: AffinePoints, *,
                 handle_weights: np.ndarray | None = None, motion: LinearTerm | None = None,
                 distance: DistancePairs | None = None,
                 wc: float = WC, wm: float = WM, wb: float = WB) -> None:
        vertices = np.asarray(vertices, dtype=np.float64)
        triangles = np.asarray(triangles, dtype=np.int64)
        n, u = basis.shape
        if vertices.shape != (n, 2):
            raise ValueError(f"vertices: expected shape ({n}, 2), got {vertices.shape}")
        self._sparse = sp.issparse(basis)
        basis_s = sp.csr_matrix(basis)
        if abs(basis_s[:u] - sp.identity(u)).max() > 1e-12:
            raise ValueError("basis: the first u rows must be the identity")
        self._basis = basis_s if self._sparse else np.asarray(basis, dtype=np.float64)
        self.rest = vertices[:u].copy()
        self._diagonal = float(np.linalg.norm(np.ptp(vertices, axis=0)))
        self._wc = float(wc)
        static, krot, self._rest_d = _arap_operators(vertices, triangles, basis_s)
        self._static = self._format(static)
        self._krot = self._format(krot)
        self._krot_t = self._format(krot.T)

        # E_M: a constant matrix and right-hand side.
        wm2 = float(wm) ** 2
        if motion is not None and len(motion.target):
            if motion.matrix.shape != (len(motion.target), 2 * u):
                raise ValueError(f"motion: expected a matrix (r, {2 * u})")
            self._static = self._static + wm2 * self._gram(motion.matrix)
            self._rhs_m = wm2 * (motion.target @ motion.matrix)
            self._const_m = wm2 * float(motion.target @ motion.target)
        else:
            self._rhs_m, self._const_m = np.zeros(2 * u), 0.0

        # E_B: a constant matrix, the right-hand side follows the previous iterate.
        self._distance = distance if distance is not None and len(distance.rest_length) else None
        self._wb2 = float(wb) ** 2
        if self._distance is not None:
            rows = self._distance.difference.rows
            if rows.shape != (len(self._distance.rest_length), u):
                raise ValueError(f"distance: expected rows (K, {u})")
            self._h_b = self._wb2 * _kron2(self._gram(rows))
            # Eq. (7)'s targets are formed along the pairs, (2, K), so that their update
            # is in place (0.94 against 1.32 ms an iteration for row e's 19,019 pairs).
            self._rest_diff_t = np.ascontiguousarray(self._distance.difference(self.rest).T)
            self._b_rows = np.ascontiguousarray(rows)
            self._b_offsets_t = np.ascontiguousarray(self._distance.difference.offsets.T)

        self.factorizations = 0
        self._x = self.rest.reshape(-1).copy()
        self._continuing = False    # is _x an iterate, a p_bar for E_B? Not the rest cage.
        self.set_handles(handles, handle_weights)

    # -- set-up ---------------------------------------------------------------------
    def _format(self, matrix: sp.spmatrix) -> np.ndarray | sp.csr_matrix:
        """Sparse CSR for a sparse basis, a contiguous dense array for a dense one."""
        return matrix.tocsr() if self._sparse else np.ascontiguousarray(matrix.toarray())

    def _gram(self, rows: np.ndarray) -> np.ndarray | sp.csr_matrix:
        """``rows^T rows`` of dense ``rows`` in the storage of the system."""
        if self._sparse:
            # Rows of enclosed points only touch the boundary unknowns.
            rows = sp.csr_matrix(rows)
            return (rows.T @ rows).tocsr()
        return rows.T @ rows

    @property
    def n_unknowns(self) -> int:
        """``u``: unknown vertices (the flattened system has ``2u`` rows)."""
        return len(self.rest)

    @property
    def unknowns(self) -> np.ndarray:
        """Current unknowns ``(u, 2)`` (a copy): the last valid solve, or the rest cage."""
        return self._x.reshape(-1, 2).copy()

    @property
    def handles(self) -> AffinePoints:
        """The current handles, ``h`` points."""
        return self._handles

    @property
    def handle_weights(self) -> np.ndarray:
        """Weight of each handle, ``(h,)`` (``wc`` unless given)."""
        return self._weights.copy()

    @property
    def targets(self) -> np.ndarray:
        """Handle targets ``(h, 2)`` of the last solve (their positions before one)."""
        return self._targets.copy()

    def mesh_vertices(self, unknowns: np.ndarray | None = None) -> np.ndarray:
        """Mesh vertices ``(n, 2)`` for ``unknowns (u, 2)`` (default: the current ones)."""
        x = self._x.reshape(-1, 2) if unknowns is None else unknowns
        return np.asarray(self._basis @ x)

    def set_handles(self, handles: AffinePoints, weights: np.ndarray | None = None) -> None:
        """Replace the handles and refactorise (the only place that factorises).

        Targets from earlier solves are reset to the new handles' current positions.

        Raises
        ------
        SolveError
            No handle, non-finite rows or weights, or a singular system.
        """
        rows = np.asarray(handles.rows, dtype=np.float64)
        u = self.n_unknowns
        if rows.ndim != 2 or rows.shape[1] != u or handles.offsets.shape != (len(rows), 2):
            raise ValueError(f"handles: expected rows (h, {u}) and offsets (h, 2)")
        if len(rows) == 0:
            raise SolveError("no handle: the cage energy is translation invariant, "
                             "pin or drag at least one point")
        weights = np.full(len(rows), self._wc) if weights is None else np.asarray(weights, float)
        if weights.shape != (len(rows),):
            raise ValueError(f"handle_weights: expected shape ({len(rows)},), got {weights.shape}")
        if not (np.isfinite(rows).all() and np.isfinite(handles.offsets).all()
                and np.isfinite(weights).all()):
            raise SolveError("handles contain NaN or infinity")
        first = self._static + self._handle_matrix(rows, weights ** 2)
        factors = [_Factor(first)]
        if self._distance is not None:
            factors.append(_Factor(first + self._h_b))
        self.factorizations += len(factors)
        self._handles, self._weights, self._factors = handles, weights, factors
        self._targets = handles(self._x.reshape(-1, 2))

    def _handle_matrix(self, rows: np.ndarray, weights2: np.ndarray) -> np.ndarray | sp.spmatrix:
        """``kron(C^T diag(w^2) C, I2)`` in the storage of the system."""
        return _kron2(self._gram(np.sqrt(weights2)[:, None] * rows))

    def _handle_rhs(self, targets: np.ndarray, weights2: np.ndarray) -> np.ndarray:
        """``(C^T diag(w^2) (targets - offsets)).flat``: the handles' linear term / -2."""
        goal = targets - self._handles.offsets
        return (self._handles.rows.T @ (weights2[:, None] * goal)).reshape(-1)

    # -- solve ----------------------------------------------------------------------
    def solve(self, targets: np.ndarray, iterations: int = 5, initial: np.ndarray | None = None,
              tol: float = 1e-5) -> SolveResult:
        """Deform the cage so that the handles reach ``targets``.

        Parameters
        ----------
        targets : (h, 2) float64
            Desired positions of the handle points.
        iterations : int
            Most local-global iterations to run (>= 1).
        initial : (u, 2) float64, optional
            Starting unknowns of a new optimisation (its first iteration runs without
            ``E_B``).  Default: continue from the last result (warm start across drag
            frames, ``E_B`` on from the first iteration), or from the rest cage before
            the first solve.
        tol : float
            Stop when an iteration of the full energy moves no unknown by more than
            ``tol`` times the rest cage's diagonal; 0 runs all iterations.

        Returns
        -------
        SolveResult

        Raises
        ------
        SolveError
            Non-finite targets or initial state, or a non-finite result; the solver
            then keeps its last valid state.
        """
        targets = np.asarray(targets, dtype=np.float64)
        if targets.shape != self._handles.offsets.shape:
            raise ValueError(f"targets: expected shape {self._handles.offsets.shape}, "
                             f"got {targets.shape}")
        if not np.isfinite(targets).all():
            raise SolveError("handle targets contain NaN or infinity")
        if iterations < 1:
            raise ValueError("iterations: must be >= 1")
        x = self._x if initial is None else np.asarray(initial, dtype=np.float64).reshape(-1)
        if x.shape != self._x.shape or not np.isfinite(x).all():
            raise SolveError(f"initial: expected finite unknowns ({self.n_unknowns}, 2)")
        limit = tol * self._diagonal
        continuing = initial is None and self._continuing
        step, done = np.inf, 0
        # Overflow is not warned about but raised below: a non-finite x never escapes.
        with np.errstate(over="ignore", invalid="ignore"):
            fixed = self._handle_rhs(targets, self._weights ** 2) + self._rhs_m
            while done < iterations:
                with_b = self._distance is not None and (done > 0 or continuing)
                rhs = self._krot @ _closest_rotations(self._krot_t @ x) + fixed
                if with_b:
                    rhs = rhs + self._distance_rhs(x)
                new = self._factors[1 if with_b else 0].solve(rhs)
                step = float(np.abs(new - x).max())
                x, done = new, done + 1
                # Convergence only counts for an iteration with the energy of later ones.
                if step <= limit and (with_b or self._distance is None):
                    break
        if not np.isfinite(x).all():
            raise SolveError("cage solve produced NaN or infinity")
        self._x, self._targets, self._continuing = x, targets.copy(), True
        converged = step <= limit and (with_b or self._distance is None)
        return SolveResult(x.reshape(-1, 2).copy(), done, converged, step / self._diagonal)

    def _distance_rhs(self, x: np.ndarray) -> np.ndarray:
        """``E_B``'s linear term / -2, with eq. (7)'s targets from the unknowns ``x``.

        Over blocks of pairs: each block's rows are read for its targets and again, from
        the cache, for its share of the term (5 iterations at row e's 19,019 pairs: 3.0
        against 4.5 ms with two passes over all the rows).
        """
        term = np.zeros((2, self.n_unknowns))
        for start in range(0, len(self._b_rows), _PAIR_BLOCK):
            block = slice(start, start + _PAIR_BLOCK)
            term += self._distance_goal(x, block) @ self._b_rows[block]
        return self._wb2 * term.T.reshape(-1)

    def _distance_goal(self, x: np.ndarray, block: slice = slice(None)) -> np.ndarray:
        """``(2, K)`` right side of ``rows @ X = goal.T`` for the pairs ``block``: eq.
        (7)'s target minus offsets."""
        offsets = self._b_offsets_t[:, block]
        target = (self._b_rows[block] @ x.reshape(-1, 2)).T + offsets
        length = np.sqrt(target[0] * target[0] + target[1] * target[1])
        rest = self._distance.rest_length[block]
        if length.min(initial=np.inf) > 0:
            target *= rest / length
        else:
            # A collapsed pair has no direction; aim at its rest offset.
            ok = length > 0
            target[:, ok] *= rest[ok] / length[ok]
            target[:, ~ok] = self._rest_diff_t[:, block][:, ~ok]
        target -= offsets
        return target

    # -- snapback -------------------------------------------------------------------
    def quadratic_form(self, handle_scale: np.ndarray | None = None
                       ) -> tuple[np.ndarray | sp.spmatrix, np.ndarray, float]:
        """Eq. (5) as ``E(x) = x^T H x + g^T x + c`` at the current state (eq. 8a).

        The rotations and eq. (7)'s targets are those fitted to the current unknowns, so
        ``E`` at the current ``x`` is the energy of the current deformation and its
        minimiser is one more global step.  The handle targets are those of the last
        solve.

        Parameters
        ----------
        handle_scale : (h,) float64, optional
            Factors on the handle weights (the paper lowers the dragged handle's weight
            on release); the energy term of handle ``k`` scales by ``handle_scale[k]^2``.

        Returns
        -------
        H : (2u, 2u) float64, dense for a dense basis, sparse CSR for a sparse one
        g : (2u,) float64
        c : float
            Over ``x = X.reshape(-1) = [x0, y0, x1, y1, ...]``.
        """
        scale = np.ones(len(self._weights)) if handle_scale is None else np.asarray(handle_scale)
        if scale.shape != self._weights.shape:
            raise ValueError(f"handle_scale: expected shape {self._weights.shape}")
        weights2 = (self._weights * scale) ** 2
        x = self._x
        h = self._static + self._handle_matrix(self._handles.rows, weights2)
        rhs = (self._krot @ _closest_rotations(self._krot_t @ x)
               + self._handle_rhs(self._targets, weights2) + self._rhs_m)
        goal = self._targets - self._handles.offsets
        c = self._rest_d + float(weights2 @ np.einsum("ij,ij->i", goal, goal)) + self._const_m
        if self._distance is not None:
            h = h + self._h_b
            b_goal = self._distance_goal(x)
            rhs = rhs + self._wb2 * (b_goal @ self._b_rows).T.reshape(-1)
            c += self._wb2 * float(np.einsum("ij,ij->", b_goal, b_goal))
        # Exactly symmetric, whatever the rounding of the products above.
        return 0.5 * (h + h.T), -2.0 * rhs, c


def _closest_rotations(ab: np.ndarray) -> np.ndarray:
    """Per-triangle rotations of the local step, in closed form.

    Parameters
    ----------
    ab : (2t,) float64
        ``[a; b]`` with ``a_t = sum w d . z`` and ``b_t = sum w (R d) . z`` over the
        triangle's rest edges ``d`` and deformed edges ``z``: the rotation by ``theta``
        maximising ``a cos(theta) + b sin(theta)`` fits best.

    Returns
    -------
    (2t,) float64
        ``[cos; sin]``; a triangle collapsed to a point keeps the identity.
    """
    a, b = ab.reshape(2, -1)
    r = np.hypot(a, b)
    if r.min() > 0:
        return (ab.reshape(2, -1) / r).reshape(-1)
    safe = np.where(r > 0, r, 1.0)
    return np.r_[np.where(r > 0, a / safe, 1.0), b / safe]


def _arap_operators(vertices: np.ndarray, triangles: np.ndarray, basis: sp.csr_matrix
                    ) -> tuple[sp.csr_matrix, sp.csr_matrix, float]:
    """The parts of eq. (6) that do not depend on the deformation.

    Edge ``e = 3 t + k`` of triangle ``t`` runs from ``triangles[t, k]`` to
    ``triangles[t, k + 1]``, with rest vector ``d_e`` and weight ``w_e`` (cotangent).

    Parameters
    ----------
    vertices : (n, 2) float64
    triangles : (t, 3) int64
    basis : (n, u) sparse

    Returns
    -------
    hessian : (2u, 2u) sparse
        ``kron(Z^T W Z, I2)``, with ``Z (3t, u)`` the deformed edges of the unknowns.
    krot : (2u, 2t) sparse
        ``kron(Z, I2)^T W [d_e | R d_e]``: ``E_D``'s linear term is ``-2 krot @ [cos; sin]``,
        and ``krot^T x`` feeds the local step (:func:`_closest_rotations`).
    constant : float
        ``sum_e w_e |d_e|^2``.
    """
    n, t = len(vertices), len(triangles)
    w = cotangent_weights(vertices, triangles).reshape(-1)
    tail, head = triangles.reshape(-1), np.roll(triangles, -1, axis=1).reshape(-1)
    e = np.arange(3 * t)
    signs = np.r_[np.ones(3 * t), -np.ones(3 * t)]
    edges = sp.csr_matrix((signs, (np.r_[e, e], np.r_[tail, head])), shape=(3 * t, n))
    z = _kron2(edges @ basis)                                       # (6t, 2u)
    rest = vertices[tail] - vertices[head]                          # (3t, 2)
    # Flattened edge row 2e + a belongs to triangle e // 3: column t of [cos | sin].
    rows, owner = np.arange(6 * t), np.repeat(e // 3, 2)
    cos_part = sp.csr_matrix((rest.reshape(-1), (rows, owner)), shape=(6 * t, t))
    sin_part = sp.csr_matrix((np.c_[-rest[:, 1], rest[:, 0]].reshape(-1), (rows, owner)),
                             shape=(6 * t, t))
    weighted = sp.diags(np.repeat(w, 2)) @ z
    krot = (weighted.T @ sp.hstack([cos_part, sin_part])).tocsr()
    return (z.T @ weighted).tocsr(), krot, float(w @ np.einsum("ij,ij->i", rest, rest))


def _kron2(matrix: np.ndarray | sp.spmatrix) -> np.ndarray | sp.csr_matrix:
    """``kron(M, I2)``: a matrix over vertices as one over ``[x0, y0, x1, y1, ...]``."""
    if sp.issparse(matrix):
        return sp.kron(matrix, sp.identity(2), format="csr")
    return np.kron(matrix, np.eye(2))
