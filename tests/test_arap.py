"""The spatial cage solver (section 5.1, eq. 5-7) and its constraint terms."""

import igl
import numpy as np
import pytest
import scipy.sparse as sp
import triangle
from scipy.spatial import cKDTree

from conftest import SAMPLE_SCENES
from crowdcage_app.geometry.mvc import mean_value_coordinates
from crowdcage_app.scene.fileformat import load_scene
from crowdcage_app.scene.paths import from_local, interaction_coordinates, tangents
from crowdcage_app.solve.arap import (CageSolver, SolveError, cotangent_weights, full_basis,
                                      reduced_basis, vertex_handles)
from crowdcage_app.solve.cage_terms import (AffinePoints, enclosed_points, interaction_terms,
                                            path_points, relative_constraint_pins)

BASES = ("reduced", "full")


def rectangle_cage(lo, hi, m: int):
    """An evenly spaced ``m``-vertex rectangle (corners kept) and its quality CDT.

    Returns ``vertices (n, 2)`` with the ``m`` boundary vertices first, ``triangles``.
    """
    corners = np.array([lo, [hi[0], lo[1]], hi, [lo[0], hi[1]]], dtype=float)
    sides = np.linalg.norm(np.roll(corners, -1, axis=0) - corners, axis=1)
    share = m * sides / sides.sum()
    count = np.maximum(1, np.floor(share).astype(int))
    while count.sum() < m:
        count[np.argmax(share - count)] += 1
    boundary = np.concatenate([corners[k] + np.outer(np.arange(count[k]) / count[k],
                                                     corners[(k + 1) % 4] - corners[k])
                               for k in range(4)])
    spacing = sides.sum() / m
    segments = np.c_[np.arange(m), (np.arange(m) + 1) % m]
    # Y: no Steiner points on the boundary, so it keeps its m vertices, first.
    mesh = triangle.triangulate({"vertices": boundary, "segments": segments},
                                f"pq30a{0.5 * spacing ** 2}Y")
    assert np.array_equal(mesh["vertices"][:m], boundary)
    return mesh["vertices"], mesh["triangles"].astype(np.int64)


def make_basis(kind: str, vertices: np.ndarray, m: int):
    if kind == "full":
        return full_basis(len(vertices))
    return reduced_basis(mean_value_coordinates(vertices[m:], vertices[:m]))


def rotation(theta: float) -> np.ndarray:
    return np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])


def side_by_side(n_frames=41, step=0.4, gap=1.2, frames=(0, 10, 20, 30, 40)):
    """Two characters walking along x, ``gap`` apart, interacting at ``frames``.

    Returns points (2 n_frames, 2), offsets, and the interaction arrays a, i, b, j, c, d.
    """
    x = 2.0 + step * np.arange(n_frames)
    points = np.concatenate([np.c_[x, np.full(n_frames, gap / 2)],
                             np.c_[x + 0.1, np.full(n_frames, -gap / 2)]])
    offsets = np.array([0, n_frames, 2 * n_frames])
    i = np.array(frames)
    a, b = np.zeros_like(i), np.ones_like(i)
    c, d = interaction_coordinates(points, offsets, a, i, b, i)
    return points, offsets, (a, i, b, i, c, d)


class CrowdInCage:
    """A crowd fully inside a rectangular cage, with its interaction terms."""

    def __init__(self, points, offsets, interactions, lo, hi, m, basis="reduced"):
        self.points, self.offsets, self.interactions = points, offsets, interactions
        self.vertices, self.triangles = rectangle_cage(lo, hi, m)
        self.m = m
        self.basis = make_basis(basis, self.vertices, m)
        self.index = np.arange(len(points))
        self.enclosed = enclosed_points(points, mean_value_coordinates(points, self.vertices[:m]),
                                        np.ones(len(points)), self.basis)
        self.motion, self.distance = interaction_terms(points, offsets, self.index, self.enclosed,
                                                       *interactions)

    def solver(self, handles, *, motion=True, distance=True, **kw):
        return CageSolver(self.vertices, self.triangles, self.basis, handles,
                          motion=self.motion if motion else None,
                          distance=self.distance if distance else None, **kw)

    def eq1_residual(self, deformed):
        """``|p_a - p_b - from_local(c, t_b)|`` and the same for ``d``, ``(2K,)``."""
        a, i, b, j, c, d = self.interactions
        t = tangents(deformed, self.offsets)
        pa, pb = deformed[self.offsets[a] + i], deformed[self.offsets[b] + j]
        return np.r_[np.linalg.norm(pa - pb - from_local(c, t[self.offsets[b] + j]), axis=1),
                     np.linalg.norm(pb - pa - from_local(d, t[self.offsets[a] + i]), axis=1)]


# -- building blocks ----------------------------------------------------------------
def test_cotangent_weights_of_a_right_isosceles_triangle():
    w = cotangent_weights(np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]), np.array([[0, 1, 2]]))
    # Edge (0, 1) is opposite the 45-degree corner 2, edge (1, 2) the right angle at 0.
    np.testing.assert_allclose(w, [[1.0, 0.0, 1.0]], atol=1e-15)


def test_path_neighbours_give_the_tangents_of_paths_py_also_at_the_ends():
    rng = np.random.default_rng(1)
    points = np.cumsum(rng.normal(size=(13, 2)), axis=0)
    offsets = np.array([0, 6, 7, 13])                   # the middle path has one point
    polygon = np.array([[-40.0, -40.0], [40.0, -40.0], [40.0, 40.0], [-40.0, 40.0]])
    basis = np.eye(4)
    inside = np.flatnonzero(np.arange(13) != 9)          # point 9 stays outside
    enclosed = enclosed_points(points[inside], mean_value_coordinates(points[inside], polygon),
                               np.full(len(inside), 0.5), basis)
    character = np.repeat(np.arange(3), np.diff(offsets))
    frame = np.arange(13) - offsets[character]
    prev, here, nxt = path_points(points, offsets, inside, enclosed, character, frame)
    np.testing.assert_allclose(here(polygon), points, atol=1e-12)
    np.testing.assert_allclose((nxt - prev)(polygon), tangents(points, offsets), atol=1e-12)
    assert not here.rows[9].any() and np.array_equal(here.offsets[9], points[9])


def test_motion_rows_vanish_at_rest_and_couple_x_and_y():
    crowd = CrowdInCage(*side_by_side(), lo=(0, -3), hi=(22, 3), m=24)
    x = crowd.vertices[:crowd.m].reshape(-1)
    assert crowd.motion.matrix.shape == (4 * 5, 2 * crowd.m)
    np.testing.assert_allclose(crowd.motion.matrix @ x, crowd.motion.target, atol=1e-10)
    # The side-by-side offset lies along R t: the x residual depends on y unknowns.
    assert np.abs(crowd.motion.matrix[0, 1::2]).max() > 1e-3


def test_relative_constraint_pins_fix_the_inside_point_and_its_neighbours():
    offsets = np.array([0, 10, 20])
    inside = np.arange(10)                               # character 0 only
    a, i = np.array([0, 1, 0]), np.array([5, 3, 4])
    b, j = np.array([1, 0, 0]), np.array([5, 0, 7])      # cut, cut (at a path end), inside
    pins = relative_constraint_pins(inside, offsets, a, i, b, j)
    np.testing.assert_array_equal(pins, [0, 1, 4, 5, 6])


def test_pinned_relative_constraints_hold_an_interaction_across_the_boundary():
    points, offsets, interactions = side_by_side(frames=(20,))
    a, i, b, j, c, d = interactions
    vertices, triangles = rectangle_cage((0.0, 0.0), (22.0, 3.0), 30)   # character 0 only
    inside = np.flatnonzero(points[:, 1] > 0)
    basis = make_basis("reduced", vertices, 30)
    enclosed = enclosed_points(points[inside], mean_value_coordinates(points[inside], vertices[:30]),
                               np.ones(len(inside)), basis)
    pins = relative_constraint_pins(inside, offsets, a, i, b, j)
    np.testing.assert_array_equal(pins, [19, 20, 21])
    pinned = enclosed.take(np.searchsorted(inside, pins))
    ends = np.flatnonzero((vertices[:30, 0] < 1e-9) | (vertices[:30, 0] > 22 - 1e-9))
    dragged = vertex_handles(basis, ends)
    handles = AffinePoints(np.r_[pinned.rows, dragged.rows], np.r_[pinned.offsets, dragged.offsets])
    solver = CageSolver(vertices, triangles, basis, handles)
    result = solver.solve(np.r_[points[pins], vertices[ends] + [0.0, 1.5]], iterations=50)
    assert result.converged
    deformed = points.copy()
    deformed[inside] = enclosed(result.unknowns)
    assert np.abs(deformed[inside] - points[inside]).max() > 1.0        # the path bent
    # Position and tangent of the inside point are kept, so eq. (1) still holds.
    np.testing.assert_allclose(deformed[pins], points[pins], atol=1e-3)
    ga, gb = offsets[a] + i, offsets[b] + j
    t = tangents(deformed, offsets)
    np.testing.assert_allclose(deformed[ga] - deformed[gb], from_local(c, t[gb]), atol=2e-3)
    np.testing.assert_allclose(deformed[gb] - deformed[ga], from_local(d, t[ga]), atol=2e-3)


# -- ARAP against libigl --------------------------------------------------------------
@pytest.mark.parametrize("iterations", [1, 3, 20])
def test_full_basis_matches_libigl_arap_with_hard_handles(iterations):
    polygon = np.array([[0, 0], [4, 0], [4, 1], [1, 1], [1, 3], [0, 3]], dtype=float)
    segments = np.c_[np.arange(6), (np.arange(6) + 1) % 6]
    mesh = triangle.triangulate({"vertices": polygon, "segments": segments}, "pq30a0.05")
    v, f = mesh["vertices"], mesh["triangles"].astype(np.int64)
    fixed = np.flatnonzero((v[:, 0] < 1e-9) | (v[:, 0] > 4 - 1e-9))
    bc = v[fixed].copy()
    right = bc[:, 0] > 2
    bc[right] = (bc[right] - [4.0, 0.5]) @ rotation(0.6).T + [3.0, 2.0]

    # libigl picks the per-triangle (ELEMENTS) energy for 2D triangles: eq. (6).
    data = igl.ARAPData()
    data.max_iter = iterations
    igl.arap_precomputation(v, f, 2, fixed.astype(np.int32), data)
    expected = igl.arap_solve(bc, data, v.copy())

    basis = full_basis(len(v))
    # A handle weight of 1e6 (1e12 squared) against cotangent weights of order one
    # makes the soft handles hard to ~1e-12.
    solver = CageSolver(v, f, basis, vertex_handles(basis, fixed),
                        handle_weights=np.full(len(fixed), 1e6))
    # libigl 2.6 writes the handles into U before its first local step; start there too.
    start = v.copy()
    start[fixed] = bc
    result = solver.solve(bc, iterations=iterations, initial=start, tol=0)
    assert result.iterations == iterations
    np.testing.assert_allclose(solver.mesh_vertices(), expected, atol=1e-10)


# -- invariances and constraint terms ----------------------------------------------------
@pytest.mark.parametrize("basis", BASES)
def test_rigid_motion_of_the_handles_moves_everything_rigidly(basis):
    crowd = CrowdInCage(*side_by_side(), lo=(0, -3), hi=(22, 3), m=24, basis=basis)
    handles = vertex_handles(crowd.basis, [0, 7, 15])
    point = np.array([[11.0, 0.5]])
    dragged = enclosed_points(point, mean_value_coordinates(point, crowd.vertices[:crowd.m]),
                           np.ones(1), crowd.basis)
    both = AffinePoints(np.r_[handles.rows, dragged.rows], np.r_[handles.offsets, dragged.offsets])
    solver = crowd.solver(both)
    turn, shift = rotation(1.1), np.array([5.0, -3.0])
    moved = both(solver.rest) @ turn.T + shift
    # The rigid motion is a fixed point of the local-global iteration...
    solver.solve(moved, iterations=1, initial=solver.rest @ turn.T + shift, tol=0)
    np.testing.assert_allclose(solver.mesh_vertices(), crowd.vertices @ turn.T + shift, atol=1e-10)
    # ... and the iteration gets there from rest (slowly: a 63-degree turn at once).
    result = solver.solve(moved, iterations=400, initial=solver.rest, tol=0)
    np.testing.assert_allclose(solver.mesh_vertices(), crowd.vertices @ turn.T + shift, atol=1e-7)
    np.testing.assert_allclose(crowd.enclosed(result.unknowns), crowd.points @ turn.T + shift,
                               atol=1e-7)
    h, g, c = solver.quadratic_form()
    x = result.unknowns.reshape(-1)
    assert abs(x @ (h @ x) + g @ x + c) < 1e-8 * c


def end_handles(crowd):
    """Handles on the boundary vertices of the cage's left and right ends."""
    v, m = crowd.vertices, crowd.m
    length = v[:, 0].max()
    ends = np.r_[np.flatnonzero(v[:m, 0] < 1e-9), np.flatnonzero(v[:m, 0] > length - 1e-9)]
    return ends, vertex_handles(crowd.basis, ends), v[ends, 0] > length / 2


def stretch_goal(crowd, factor):
    """Left end in place, right end moved along the walk: the cage ``factor`` longer."""
    ends, _, right = end_handles(crowd)
    goal = crowd.vertices[ends].copy()
    goal[right, 0] *= factor
    return goal


def bend_goal(crowd, angle):
    """Left end in place, right end turned by ``angle`` as if the centre line were an arc
    of its own length (so a bend, not a stretch)."""
    ends, _, right = end_handles(crowd)
    length = crowd.vertices[:, 0].max()
    radius = length / angle
    turn = rotation(angle)
    arc_end = radius * np.array([np.sin(angle), 1.0 - np.cos(angle)])
    # The pivot of the rotation that takes the centre line's end to the arc's end.
    pivot = np.linalg.solve(np.eye(2) - turn, arc_end - turn @ [length, 0.0])
    goal = crowd.vertices[ends].copy()
    goal[right] = (goal[right] - pivot) @ turn.T + pivot
    return goal


def drag(crowd, goal, frames=5, tol=1e-9, **solver_kw):
    """Drag the end handles to ``goal`` over a few warm-started frames, then converge.

    Returns the deformed path points, the solver and the last result.
    """
    ends, handles, _ = end_handles(crowd)
    solver = crowd.solver(handles, **solver_kw)
    start = crowd.vertices[ends]
    for s in np.linspace(0.0, 1.0, frames + 1)[1:]:
        solver.solve(start + s * (goal - start), iterations=5)
    result = solver.solve(goal, iterations=1000, tol=tol)
    assert result.converged
    return crowd.enclosed(result.unknowns), solver, result


@pytest.mark.parametrize("goal, reduction", [(lambda crowd: stretch_goal(crowd, 1.3), 0.2),
                                             (lambda crowd: bend_goal(crowd, np.pi / 2), 0.3)],
                         ids=["stretch", "bend"])
def test_motion_constraints_keep_eq1_inside_the_cage(goal, reduction):
    crowd = CrowdInCage(*side_by_side(), lo=(0, -3), hi=(22, 3), m=30)
    with_m = crowd.eq1_residual(drag(crowd, goal(crowd), distance=False)[0]).max()
    without = crowd.eq1_residual(drag(crowd, goal(crowd), wm=0.0, distance=False)[0]).max()
    # Both skew the local frames: the stretch lengthens the tangents (the side-by-side
    # offset should grow with them), the bend shortens the inner path's more.
    assert without > 0.25
    # Both lines of eq. (1) cannot hold exactly once the two tangents differ in length.
    assert with_m < reduction * without


def test_distance_preservation_counters_the_stretch_of_the_local_frames():
    crowd = CrowdInCage(*side_by_side(), lo=(0, -3), hi=(22, 3), m=30)
    a, i, b, j = crowd.interactions[:4]
    ga, gb = crowd.offsets[a] + i, crowd.offsets[b] + j
    rest = np.linalg.norm(crowd.points[ga] - crowd.points[gb], axis=1)

    def distance_change(**kw):
        q = drag(crowd, stretch_goal(crowd, 1.3), **kw)[0]
        return np.abs(np.linalg.norm(q[ga] - q[gb], axis=1) / rest - 1).max()

    off, on = distance_change(distance=False), distance_change()
    assert off > 0.2                        # E_M alone widens the pairs with the tangents
    # E_B and E_M pull against each other with equal weights (20, 20) in the paper.
    assert on < 0.6 * off


def test_collapsed_pairs_aim_at_their_rest_offset():
    # Two characters on one path: every interaction pair has no direction to keep.
    points, offsets, _ = side_by_side()
    points[41:] = points[:41]
    frames = np.array([0, 10, 20, 30, 40])
    a, b = np.zeros(5, np.int64), np.ones(5, np.int64)
    c, d = interaction_coordinates(points, offsets, a, frames, b, frames)
    crowd = CrowdInCage(points, offsets, (a, frames, b, frames, c, d), lo=(0, -3), hi=(22, 3), m=30)
    assert (crowd.distance.rest_length == 0).all()
    q = drag(crowd, bend_goal(crowd, np.pi / 2))[0]
    assert np.isfinite(q).all()
    np.testing.assert_allclose(q[frames], q[41 + frames], atol=1e-9)


def test_s_curve_of_the_march_block_keeps_neighbour_distances():
    scene = load_scene(SAMPLE_SCENES / "march.crowd")
    points, n = scene.points, scene.n_characters
    frames = np.diff(scene.offsets)
    assert (frames == frames[0]).all() and np.ptp(scene.times.reshape(n, -1), axis=0).max() == 0
    inter = scene.spatial
    crowd = CrowdInCage(points, scene.offsets,
                        (inter.a, inter.i, inter.b, inter.j, inter.c, inter.d),
                        lo=points.min(axis=0) - 1.0, hi=points.max(axis=0) + 1.0, m=40)
    # Nine handles on the centre line, dragged onto one period of a +-4 m sine: an S.
    xs = np.linspace(points[:, 0].min(), points[:, 0].max(), 9)
    centre = np.c_[xs, np.full(9, points[:, 1].mean())]
    handles = enclosed_points(centre, mean_value_coordinates(centre, crowd.vertices[:40]),
                              np.ones(9), crowd.basis)
    goal = centre + np.c_[np.zeros(9), 4.0 * np.sin(np.linspace(0, 2 * np.pi, 9))]
    solver = crowd.solver(handles)
    for s in np.linspace(0.1, 1.0, 10):
        result = solver.solve(centre + s * (goal - centre), iterations=5)
    result = solver.solve(goal, iterations=50)
    assert result.converged
    assert np.abs(handles(result.unknowns) - goal).max() < 0.05
    deformed = crowd.enclosed(result.unknowns)
    assert np.ptp(deformed[:, 1]) > 10.0                      # it did bend
    before, after = points.reshape(n, frames[0], 2), deformed.reshape(n, frames[0], 2)
    ratios = np.concatenate([cKDTree(after[:, f]).query(after[:, f], k=2)[0][:, 1]
                             / cKDTree(before[:, f]).query(before[:, f], k=2)[0][:, 1]
                             for f in range(frames[0])])
    assert 0.5 <= ratios.min() and ratios.max() <= 2.0


# -- precompute / solve split, snapback form ---------------------------------------------
def test_drag_frames_reuse_the_factorisation_and_warm_start():
    crowd = CrowdInCage(*side_by_side(), lo=(0, -3), hi=(22, 3), m=30)
    _, solver, _ = drag(crowd, bend_goal(crowd, np.pi / 2))
    assert solver.factorizations == 2              # without and with E_B, once
    # A still mouse: the warm start continues the optimisation, E_B stays on.
    again = solver.solve(solver.targets, iterations=5)
    assert again.converged and again.iterations == 1
    # A fresh optimisation from the rest cage runs its first iteration without E_B.
    fresh = solver.solve(solver.targets, iterations=1, initial=solver.rest, tol=0)
    assert not fresh.converged
    solver.set_handles(vertex_handles(crowd.basis, [0, 5]))
    assert solver.factorizations == 4


@pytest.mark.parametrize("basis", BASES)
def test_quadratic_form_is_the_energy_at_the_current_rotations(basis):
    crowd = CrowdInCage(*side_by_side(), lo=(0, -3), hi=(22, 3), m=24, basis=basis)
    _, solver, result = drag(crowd, bend_goal(crowd, np.pi / 2), tol=1e-12)
    x0 = result.unknowns
    h, g, c = solver.quadratic_form()
    assert h.shape == (2 * solver.n_unknowns,) * 2 and sp.issparse(h) == (basis == "full")
    assert abs(h - h.T).max() == 0
    # Converged: the current state minimises its own quadratic model.
    assert np.abs(2 * (h @ x0.reshape(-1)) + g).max() < 1e-5 * np.abs(g).max()

    scale = np.linspace(0.1, 1.0, len(solver.handle_weights))
    h, g, c = solver.quadratic_form(handle_scale=scale)
    x = x0 + np.random.default_rng(0).normal(scale=0.3, size=x0.shape)
    expected = direct_energy(crowd, solver, x0, x, scale)
    flat = x.reshape(-1)
    assert flat @ (h @ flat) + g @ flat + c == pytest.approx(expected, rel=1e-9)


def direct_energy(crowd, solver, current, x, scale):
    """Eq. (5) at ``x`` written out, rotations by SVD and eq. (7) targets from ``current``."""
    v, f = crowd.vertices, crowd.triangles
    w = cotangent_weights(v, f)
    now, at = solver.mesh_vertices(current), solver.mesh_vertices(x)
    e_d = 0.0
    for t, tri in enumerate(f):
        edges = [(tri[k], tri[(k + 1) % 3]) for k in range(3)]
        rest = np.array([v[p] - v[q] for p, q in edges])
        cov = sum(w[t, k] * np.outer(now[p] - now[q], rest[k]) for k, (p, q) in enumerate(edges))
        left, _, right = np.linalg.svd(cov)
        rot = left @ np.diag([1.0, np.linalg.det(left @ right)]) @ right
        e_d += sum(w[t, k] * np.sum((at[p] - at[q] - rot @ rest[k]) ** 2)
                   for k, (p, q) in enumerate(edges))
    handles, targets = solver.handles, solver.targets
    e_c = np.sum((100.0 * scale) ** 2 * np.sum((handles(x) - targets) ** 2, axis=1))
    e_m = 400.0 * np.sum((crowd.motion.matrix @ x.reshape(-1) - crowd.motion.target) ** 2)
    pairs = crowd.distance
    bar = pairs.difference(current)
    goal = bar * (pairs.rest_length / np.linalg.norm(bar, axis=1))[:, None]
    e_b = 400.0 * np.sum((pairs.difference(x) - goal) ** 2)
    return e_d + e_c + e_m + e_b


# -- failures are harmless -----------------------------------------------------------------
def test_nan_targets_raise_and_keep_the_last_valid_state():
    crowd = CrowdInCage(*side_by_side(), lo=(0, -3), hi=(22, 3), m=24)
    _, solver, _ = drag(crowd, bend_goal(crowd, np.pi / 2))
    before = solver.unknowns
    for bad in (np.nan, np.inf):
        targets = solver.targets.copy()
        targets[1, 0] = bad
        with pytest.raises(SolveError, match="NaN or infinity"):
            solver.solve(targets)
    with pytest.raises(SolveError, match="initial"):
        solver.solve(solver.targets, initial=np.full(before.shape, np.nan))
    # Finite targets whose solve overflows: caught on the way out, not returned.
    with pytest.raises(SolveError, match="produced NaN or infinity"):
        solver.solve(np.full_like(solver.targets, 1e306))
    np.testing.assert_array_equal(solver.unknowns, before)
    assert np.isfinite(solver.mesh_vertices()).all()


@pytest.mark.parametrize("basis", BASES)
def test_singular_systems_raise_a_clear_error(basis):
    crowd = CrowdInCage(*side_by_side(), lo=(0, -3), hi=(22, 3), m=24, basis=basis)
    u = crowd.m if basis == "reduced" else len(crowd.vertices)
    with pytest.raises(SolveError, match="no handle"):
        crowd.solver(AffinePoints(np.zeros((0, u)), np.zeros((0, 2))))
    # A handle on a point outside the cage does not move any unknown.
    outside = AffinePoints(np.zeros((1, u)), np.array([[50.0, 50.0]]))
    with pytest.raises(SolveError, match="singular"):
        crowd.solver(outside)
    with pytest.raises(SolveError, match="NaN"):
        crowd.solver(AffinePoints(np.full((1, u), np.nan), np.zeros((1, 2))))


def test_degenerate_triangles_raise():
    v = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [1.0, 1.0]])
    with pytest.raises(SolveError, match="degenerate"):
        CageSolver(v, np.array([[0, 1, 2], [0, 2, 3]]), full_basis(4),
                   vertex_handles(full_basis(4), [0]))
