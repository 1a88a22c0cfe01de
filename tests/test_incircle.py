"""The paper's incircle method (sections 3.1-3.2): physics, known answers, invariances, degeneracies.

Independent references used here: the classical incentre formula (triangle vertices from pairwise
line intersections, weighted by the opposite side lengths), explicit cross products for the
equilibrium, barycentric coordinates by least squares, and dense sampling of the grasp plane.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from graspopt import Contacts, GraspError, grasp_matrix, incircle_grasp, incircle_grasp_batch
from graspopt.incircle import INCIRCLE_REASONS

SETTINGS = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


# ---------------------------------------------------------------- helpers


def code_of(text: str) -> int:
    """Reason code of the reason that starts with ``text``."""
    codes = [k for k, r in enumerate(INCIRCLE_REASONS) if r is not None and r.startswith(text)]
    assert len(codes) == 1, text
    return codes[0]


def plane_frame(points):
    """Unit plane normal and an in-plane basis (u, v) of the contact triangle."""
    r = np.asarray(points, float)
    n = np.cross(r[1] - r[0], r[2] - r[0])
    n /= np.linalg.norm(n)
    u = (r[1] - r[0]) / np.linalg.norm(r[1] - r[0])
    return n, u, np.cross(n, u)


def projected_lines(contacts):
    """Contact points and unit in-plane directions of the projected normal lines."""
    n, _, _ = plane_frame(contacts.points)
    d = contacts.normals - np.outer(contacts.normals @ n, n)
    return contacts.points, d / np.linalg.norm(d, axis=1, keepdims=True)


def line_distance(x, point, direction):
    """Distance from ``x`` to the line ``point + t direction`` (unit direction), in 3-D."""
    return float(np.linalg.norm(np.cross(x - point, direction)))


def classical_incentre(contacts):
    """Incentre by the textbook formula: vertices from pairwise intersections, weighted by the
    lengths of the opposite sides. Valid only when no two lines are parallel."""
    p, d = projected_lines(contacts)
    _, u, v = plane_frame(p)
    P = np.c_[(p - p[0]) @ u, (p - p[0]) @ v]
    D = np.c_[d @ u, d @ v]
    vertices = []
    for i, j in ((1, 2), (2, 0), (0, 1)):  # vertex k is opposite line k
        t = np.linalg.solve(np.c_[D[i], -D[j]], P[j] - P[i])
        vertices.append(P[i] + t[0] * D[i])
    V = np.array(vertices)
    sides = np.array([np.linalg.norm(V[1] - V[2]), np.linalg.norm(V[2] - V[0]), np.linalg.norm(V[0] - V[1])])
    if sides.sum() <= 1e-6 * np.ptp(p, axis=0).max():
        return V.mean(axis=0) @ np.array([u, v]) + p[0]  # (nearly) concurrent: the formula is 0/0
    x = sides @ V / sides.sum()
    return p[0] + x[0] * u + x[1] * v


def barycentric_lstsq(points, x):
    """Barycentric coordinates of ``x`` (in the plane of ``points``) by least squares."""
    M = np.vstack([np.asarray(points, float).T, np.ones(3)])
    return np.linalg.lstsq(M, np.r_[x, 1.0], rcond=None)[0]


def line_sines(contacts):
    """|sin| of the angles between the three projected lines."""
    _, d = projected_lines(contacts)
    n, _, _ = plane_frame(contacts.points)
    return [abs(float(np.cross(d[i], d[j]) @ n)) for i, j in ((1, 2), (2, 0), (0, 1))]


def is_generic(contacts, min_sine=1e-3):
    """Well-separated, non-collinear contacts; normals well off the plane normal; no two lines
    near parallel. Degenerate cases have their own tests."""
    r = contacts.points
    edges = [np.linalg.norm(r[i] - r[j]) for i, j in ((0, 1), (1, 2), (0, 2))]
    L = max(edges)
    if L < 1e-6 or min(edges) < 1e-2 * L:
        return False
    area2 = np.linalg.norm(np.cross(r[1] - r[0], r[2] - r[0]))
    if area2 < 1e-2 * L * L:
        return False
    n, _, _ = plane_frame(r)
    if np.any(np.abs(contacts.normals @ n) > 0.99):
        return False
    return min(line_sines(contacts)) > min_sine


def rotation_matrices():
    return (
        st.lists(st.floats(-1, 1), min_size=4, max_size=4)
        .filter(lambda q: np.linalg.norm(q) > 0.1)
        .map(lambda q: Rotation.from_quat(q).as_matrix())
    )


coords = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)
vectors = st.lists(coords, min_size=3, max_size=3).map(np.array)


@st.composite
def grasps(draw):
    """Three contacts in a box of side ~2 (scaled), normals roughly towards the centroid."""
    scale = draw(st.floats(1e-3, 10.0))
    points = np.array([draw(vectors) for _ in range(3)]) * scale
    centre = points.mean(axis=0)
    jitter = np.array([draw(vectors) for _ in range(3)])
    normals = (centre - points) / scale + 0.7 * jitter
    assume(np.all(np.linalg.norm(normals, axis=1) > 1e-3))
    mu = draw(st.floats(0.1, 1.5))
    return Contacts(points, normals, mu)


def all_finite(result):
    return all(
        np.isfinite(np.asarray(getattr(result, f), float)).all()
        for f in (
            "centre",
            "radius",
            "directions",
            "internal",
            "edge_components",
            "plane_normal",
            "barycentric",
            "cone_margin",
        )
    )


def equilibrium_residual(contacts, forces):
    """Relative residual of sum f = 0 and sum r x f = 0 (moment about the world origin)."""
    w = grasp_matrix(contacts.points) @ forces.ravel()
    fmax = np.abs(forces).max()
    rmax = max(np.abs(contacts.points).max(), np.ptp(contacts.points, axis=0).max())
    return max(np.abs(w[:3]).max() / fmax, np.abs(w[3:]).max() / (fmax * rmax))


# ---------------------------------------------------------------- physics, property-based


@SETTINGS
@given(grasps())
def test_internal_forces_self_equilibrate_and_feasible_ones_lie_in_their_cones(contacts):
    assume(is_generic(contacts))
    res = incircle_grasp(contacts)
    assert all_finite(res)
    f = res.internal
    assert np.linalg.norm(f, axis=1).max() == pytest.approx(1.0, abs=1e-12)
    assert equilibrium_residual(contacts, f) <= 1e-9
    # Explicit cross products, moments about the world origin (eq. 1, erratum).
    assert np.linalg.norm(np.cross(contacts.points, f).sum(axis=0)) <= 1e-9 * np.abs(contacts.points).max()
    # Forces lie along e_iG with the sign of the barycentric coordinate, times one common sign.
    along = np.einsum("ij,ij->i", f, res.directions)
    np.testing.assert_allclose(f, along[:, None] * res.directions, atol=1e-12)
    signs = {np.sign(a * b) for a, b in zip(along, res.barycentric, strict=True) if abs(a * b) > 1e-12}
    assert len(signs) <= 1
    # Cone margins agree with the contacts' own angular margins of these forces.
    np.testing.assert_allclose(res.cone_margin, contacts.angular_margin(f), atol=1e-9)
    if res.feasible:
        assert res.reason is None
        assert contacts.in_cone(f, tol=1e-9).all()
        assert (res.cone_margin >= -1e-9).all()
        cos = np.einsum("ij,ij->i", contacts.normals, f) / np.linalg.norm(f, axis=1)
        assert (cos >= 1.0 / np.sqrt(1.0 + contacts.mu**2) - 1e-9).all()
    else:
        assert res.reason in INCIRCLE_REASONS[1:]


@SETTINGS
@given(grasps())
def test_centre_is_the_incentre_of_the_projected_normal_lines(contacts):
    assume(is_generic(contacts, min_sine=1e-2))
    res = incircle_grasp(contacts)
    p, d = projected_lines(contacts)
    L = np.ptp(contacts.points, axis=0).max()
    # In the grasp plane, equidistant from the three lines, at the incircle radius.
    assert abs((res.centre - p[0]) @ res.plane_normal) <= 1e-9 * L
    dist = [line_distance(res.centre, p[i], d[i]) for i in range(3)]
    np.testing.assert_allclose(dist, res.radius, atol=1e-9 * L)
    # The textbook incentre formula agrees; it also picks the incircle, not an excircle.
    np.testing.assert_allclose(res.centre, classical_incentre(contacts), atol=1e-7 * L)
    np.testing.assert_allclose(res.barycentric, barycentric_lstsq(p, res.centre), atol=1e-7)


def test_centre_minimises_the_largest_distance_to_the_lines():
    # The erratum: the incentre minimises the largest deviation (not the sum). Sample the plane.
    rng = np.random.default_rng(3)
    checked = 0
    for _ in range(40):
        p = rng.normal(size=(3, 3))
        c = Contacts(p, -p + 0.8 * rng.normal(size=(3, 3)), 0.5)
        if not is_generic(c, 1e-2):
            continue
        res = incircle_grasp(c)
        pts, d = projected_lines(c)
        _, u, v = plane_frame(pts)
        span = 3 * np.ptp(pts, axis=0).max() + 3 * res.radius
        samples = res.centre + span * (rng.uniform(-1, 1, (4000, 1)) * u + rng.uniform(-1, 1, (4000, 1)) * v)
        worst = np.max([np.linalg.norm(np.cross(samples - pts[i], d[i]), axis=1) for i in range(3)], axis=0)
        assert worst.min() >= res.radius * (1 - 1e-9)
        checked += 1
    assert checked >= 20


def test_edge_components_reconstruct_the_internal_forces():
    rng = np.random.default_rng(4)
    seen_signs = set()
    for _ in range(60):
        p = rng.normal(size=(3, 3))
        c = Contacts(p, -p + 0.5 * rng.normal(size=(3, 3)), 0.8)
        if not is_generic(c):
            continue
        res = incircle_grasp(c)
        r = c.points
        e = {(i, j): (r[j] - r[i]) / np.linalg.norm(r[j] - r[i]) for i, j in ((0, 1), (1, 2), (2, 0))}
        f12, f23, f31 = res.edge_components
        rebuilt = np.array(
            [
                f12 * e[0, 1] - f31 * e[2, 0],
                f23 * e[1, 2] - f12 * e[0, 1],
                f31 * e[2, 0] - f23 * e[1, 2],
            ]
        )
        np.testing.assert_allclose(rebuilt, res.internal, atol=1e-12)
        # All edges are compressed exactly when G is inside the contact triangle.
        inside = bool((res.barycentric > 0).all())
        assert inside == bool((res.edge_components > 0).all())
        seen_signs.add(inside)
    assert seen_signs == {True, False}


@SETTINGS
@given(grasps(), rotation_matrices(), vectors, st.permutations([0, 1, 2]))
def test_invariant_under_rigid_motion_and_finger_permutation(contacts, R, t, perm):
    assume(is_generic(contacts))
    res = incircle_grasp(contacts)
    L = np.ptp(contacts.points, axis=0).max()
    moved = Contacts(contacts.points[perm] @ R.T + t, contacts.normals[perm] @ R.T, contacts.mu[perm])
    out = incircle_grasp(moved)
    np.testing.assert_allclose(out.centre, R @ res.centre + t, atol=1e-8 * (L + np.abs(t).max()))
    np.testing.assert_allclose(out.radius, res.radius, atol=1e-8 * L)
    np.testing.assert_allclose(out.internal, res.internal[perm] @ R.T, atol=1e-8)
    np.testing.assert_allclose(out.directions, res.directions[perm] @ R.T, atol=1e-8)
    np.testing.assert_allclose(out.barycentric, res.barycentric[perm], atol=1e-8)
    np.testing.assert_allclose(out.cone_margin, res.cone_margin[perm], atol=1e-8)
    assert out.feasible == res.feasible
    # Edge compressions are attached to unordered pairs of fingers.
    pairs = ((0, 1), (1, 2), (2, 0))
    before = {frozenset(pr): x for pr, x in zip(pairs, res.edge_components, strict=True)}
    after = {frozenset((perm[i], perm[j])): x for (i, j), x in zip(pairs, out.edge_components, strict=True)}
    for key, value in before.items():
        assert after[key] == pytest.approx(value, abs=1e-8)


# ---------------------------------------------------------------- analytic cases


def test_sphere_equator_grasp_centre_is_the_sphere_centre():
    centre = np.array([0.1, -0.2, 0.3])
    t = np.deg2rad([0.0, 120.0, 240.0])
    radial = np.c_[np.cos(t), np.sin(t), np.zeros(3)]
    c = Contacts(centre + 0.04 * radial, -radial, 0.3)
    res = incircle_grasp(c)
    np.testing.assert_allclose(res.centre, centre, atol=1e-15)
    assert res.radius == pytest.approx(0.0, abs=1e-15)
    assert res.feasible and res.reason is None
    # Forces along the normals, equal by symmetry; full cone margin.
    np.testing.assert_allclose(res.internal, -radial, atol=1e-12)
    np.testing.assert_allclose(res.cone_margin, math.atan(0.3), atol=1e-12)
    np.testing.assert_allclose(res.barycentric, 1 / 3, atol=1e-12)


def test_sphere_any_three_points_give_the_circumcentre_of_the_contacts():
    # Inward sphere normals all pass through the centre: the projected lines meet at the centre's
    # projection onto the grasp plane, the circumcentre of the contact triangle.
    rng = np.random.default_rng(5)
    centre = np.array([0.02, 0.01, -0.03])
    for _ in range(20):
        radial = rng.normal(size=(3, 3))
        radial /= np.linalg.norm(radial, axis=1, keepdims=True)
        c = Contacts(centre + 0.05 * radial, -radial, 0.5)
        res = incircle_grasp(c)
        n, _, _ = plane_frame(c.points)
        expected = centre - ((centre - c.points[0]) @ n) * n
        np.testing.assert_allclose(res.centre, expected, atol=1e-12)
        assert res.radius <= 1e-12
        d = np.linalg.norm(c.points - res.centre, axis=1)
        np.testing.assert_allclose(d, d[0], rtol=1e-9)
        # Feasible exactly when the circumcentre is inside the triangle (an acute triangle)
        # and every in-plane force stays inside its cone.
        inside = (barycentric_lstsq(c.points, expected) > 1e-9).all()
        if not inside:
            assert not res.feasible


def test_sphere_contacts_on_one_side_pull_even_though_e_iG_is_inside_every_cone():
    # Three contacts within 100 degrees of the equator: an obtuse triangle whose circumcentre,
    # the grasp centre, lies outside it. Every e_iG is the projected normal (inside a cone with
    # mu = 0.2 only if the normal lies near the plane: it does, the contacts are on the equator),
    # but the force at the middle contact must pull to balance: infeasible, and said so.
    t = np.deg2rad([0.0, 50.0, 100.0])
    radial = np.c_[np.cos(t), np.sin(t), np.zeros(3)]
    c = Contacts(0.05 * radial, -radial, 0.2)
    res = incircle_grasp(c)
    np.testing.assert_allclose(res.centre, 0.0, atol=1e-15)
    assert np.all(np.einsum("ij,ij->i", c.normals, res.directions) > 0.99)
    assert res.barycentric[1] < 0
    assert not res.feasible
    # Either sign of g makes some finger pull: contact 1 with g > 0 (the better sign here).
    assert res.reason_code == code_of(
        "no sign of g keeps the internal forces in their cones: with the "
        "better sign, the force at contact 1 pulls"
    )
    assert res.internal[1] @ c.normals[1] < 0  # the actual force points out of the object
    assert res.cone_margin[1] < 0
    # The paper's rule: G is inside every cone, but outside the triangle.
    paper = incircle_grasp(c, rule="paper")
    assert paper.reason_code == code_of(
        "the grasp centre lies outside the contact triangle, beyond the edge opposite contact 1"
    )


def test_cylinder_side_contacts_at_one_height_centre_on_the_axis():
    R, z0 = 0.03, 0.07
    axis_point = np.array([0.2, 0.1, 0.0])
    t = np.deg2rad([10.0, 130.0, 250.0])
    radial = np.c_[np.cos(t), np.sin(t), np.zeros(3)]
    tilt = Rotation.from_rotvec([0.3, -0.2, 0.1]).as_matrix()  # any axis direction
    pts = (axis_point + R * radial + [0, 0, z0]) @ tilt.T
    c = Contacts(pts, -radial @ tilt.T, 0.4)
    res = incircle_grasp(c)
    np.testing.assert_allclose(res.centre, (axis_point + np.array([0.0, 0.0, z0])) @ tilt.T, atol=1e-14)
    np.testing.assert_allclose(
        res.plane_normal, tilt[:, 2] * np.sign(res.plane_normal @ tilt[:, 2]), atol=1e-12
    )
    assert res.feasible
    # Forces along the radial normals with magnitudes balancing their directions.
    np.testing.assert_allclose(
        np.einsum("ij,ij->i", res.internal, c.normals), np.linalg.norm(res.internal, axis=1), rtol=1e-12
    )
    assert equilibrium_residual(c, res.internal) <= 1e-12


def test_box_three_faces_two_parallel_lines_give_the_half_strip_incircle():
    # Fingers on the faces x = -a and x = +a push along +-x at heights y1, y2 (parallel lines),
    # the third on y = -b pushes +y at x = x3. The strip |y - ym| <= w/2 is closed by x = x3 on
    # either side; the limit incircle has radius w/2, centre (x3 +- w/2, ym). The one kept is the
    # more compressive grasp: the larger smallest barycentric coordinate.
    a, b, y1, y2, x3 = 0.05, 0.04, 0.012, -0.008, -0.015
    pts = np.array([[-a, y1, 0.0], [a, y2, 0.0], [x3, -b, 0.0]])
    nrm = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    w, ym = abs(y1 - y2), 0.5 * (y1 + y2)
    candidates = [np.array([x3 + s * w / 2, ym, 0.0]) for s in (1, -1)]
    worst = [barycentric_lstsq(pts, g).min() for g in candidates]
    expected = candidates[int(np.argmax(worst))]
    assert abs(worst[0] - worst[1]) > 1e-3  # the choice is not a tie
    for R, t in ((np.eye(3), np.zeros(3)), (Rotation.from_rotvec([0.4, 0.5, -0.3]).as_matrix(), [1.0, 2, 3])):
        c = Contacts(pts @ R.T + t, nrm @ R.T, 0.5)
        res = incircle_grasp(c)
        np.testing.assert_allclose(res.centre, R @ expected + t, atol=1e-12)
        assert res.radius == pytest.approx(w / 2, abs=1e-12)
        assert all_finite(res)
        assert equilibrium_residual(c, res.internal) <= 1e-9
    assert max(worst) > 1e-3 and res.feasible == bool((res.cone_margin >= 0).all())


def test_box_opposite_fingers_on_one_line_squeeze_with_the_third_idle():
    # Two coincident lines (an antipodal pair) crossed by the third: the incircle shrinks to the
    # crossing point on the segment between the pair; the third finger carries no internal force.
    pts = np.array([[-0.05, 0.0, 0.0], [0.05, 0.0, 0.0], [0.02, -0.04, 0.0]])
    nrm = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    res = incircle_grasp(Contacts(pts, nrm, 0.5))
    np.testing.assert_allclose(res.centre, [0.02, 0.0, 0.0], atol=1e-15)
    assert res.radius == pytest.approx(0.0, abs=1e-15)
    np.testing.assert_allclose(res.internal, [[1, 0, 0], [-1, 0, 0], [0, 0, 0]], atol=1e-12)
    np.testing.assert_allclose(res.edge_components, [1.0, 0.0, 0.0], atol=1e-12)
    assert res.feasible


def test_three_four_five_triangle_has_its_known_incentre():
    # Lines y = 0, x = 0 and 3x + 4y = 12 bound the 3-4-5 triangle (0,0), (4,0), (0,3), whose
    # incircle has centre (1, 1) and radius (3 + 4 - 5) / 2 = 1. Contacts on each line, normals
    # along the lines plus an out-of-plane part that the projection removes; scaled to
    # centimetres and placed in a tilted plane.
    p2 = np.array([[3.0, 0.0], [0.0, 2.0], [2.0, 1.5]])
    d2 = np.array([[-1.0, 0.0], [0.0, -1.0], [-4.0, 3.0]]) / [[1.0], [1.0], [5.0]]
    off = np.array([0.5, -0.2, 0.3])
    R = Rotation.from_rotvec([0.7, -0.1, 0.4]).as_matrix()
    t = np.array([0.3, -0.1, 0.2])
    scale = 0.01
    pts = (np.c_[p2, np.zeros(3)] * scale) @ R.T + t
    nrm = np.c_[d2, off] @ R.T
    res = incircle_grasp(Contacts(pts, nrm, 1.0))
    np.testing.assert_allclose(res.centre, R @ (scale * np.array([1.0, 1.0, 0.0])) + t, atol=1e-15)
    assert res.radius == pytest.approx(scale, rel=1e-12)
    np.testing.assert_allclose(res.barycentric, barycentric_lstsq(pts, res.centre), atol=1e-12)


def test_grasp_centre_on_a_contact_has_no_internal_force():
    # Lines 2 and 3 pass through contact 0, and so does line 0: G = r_0.
    pts = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.1, 0.0]])
    nrm = np.array([[1.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    res = incircle_grasp(Contacts(pts, nrm, 0.5))
    assert not res.feasible
    assert res.reason_code == code_of("the grasp centre coincides with contact 0")
    np.testing.assert_allclose(res.centre, pts[0], atol=1e-15)
    np.testing.assert_array_equal(res.internal, 0.0)
    np.testing.assert_array_equal(res.directions[0], 0.0)
    assert all_finite(res)


def test_forces_leaving_a_cone_are_reported_with_the_contact():
    # Equilateral contacts; normal 2 tilted 40 degrees out of plane with mu = 0.5 (27 degrees).
    t = np.deg2rad([90.0, 210.0, 330.0])
    radial = np.c_[np.cos(t), np.sin(t), np.zeros(3)]
    nrm = -radial.copy()
    nrm[2] = np.cos(np.deg2rad(40)) * nrm[2] + [0, 0, np.sin(np.deg2rad(40))]
    res = incircle_grasp(Contacts(0.05 * radial, nrm, 0.5))
    assert not res.feasible
    assert res.reason_code == code_of(
        "no sign of g keeps the internal forces in their cones: with the "
        "better sign, the force at contact 2 leaves"
    )
    assert incircle_grasp(Contacts(0.05 * radial, nrm, 0.5), rule="paper").reason_code == code_of(
        "the grasp centre lies outside the friction cone of contact 2"
    )
    assert res.cone_margin[2] == pytest.approx(math.atan(0.5) - np.deg2rad(40), abs=1e-12)
    assert res.cone_margin[0] == pytest.approx(math.atan(0.5), abs=1e-12)


# ---------------------------------------------------------------- degenerate geometry


def _degenerate_cases():
    e = np.eye(3)
    tri = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.1, 0.0]])
    inward = np.array([[1.0, 1.0, 0.0], [-1.0, 0.2, 0.0], [0.2, -1.0, 0.0]])
    collinear = np.array([[0.0, 0, 0], [0.1, 0, 0], [0.3, 0, 0]])
    return {
        "coincident 0-1": (np.array([tri[0], tri[0], tri[2]]), inward, "contacts 0 and 1 coincide"),
        "coincident 1-2": (np.array([tri[0], tri[1], tri[1] + 1e-13]), inward, "contacts 1 and 2 coincide"),
        "all coincident": (np.zeros((3, 3)), inward, "contacts 0 and 1 coincide"),
        "collinear": (collinear, inward, "the three contacts are collinear"),
        "perpendicular normal": (
            tri,
            np.array([inward[0], e[2], inward[2]]),
            "the normal at contact 1 is perpendicular",
        ),
        "all parallel": (tri, np.array([e[0], -e[0], e[0]]), "the three projected normal lines are parallel"),
    }


@pytest.mark.parametrize("name", list(_degenerate_cases()))
def test_degenerate_geometry_is_infeasible_with_a_reason_and_finite(name):
    pts, nrm, reason = _degenerate_cases()[name]
    res = incircle_grasp(Contacts(pts, nrm, 0.5))
    assert not res.feasible
    assert res.reason.startswith(reason)
    assert all_finite(res)
    np.testing.assert_allclose(res.centre, pts.mean(axis=0), atol=1e-15)
    np.testing.assert_array_equal(res.internal, 0.0)
    batch = incircle_grasp_batch(pts[None], nrm[None], 0.5)
    assert batch.reason(0) == res.reason
    np.testing.assert_allclose(batch.centre[0], res.centre, atol=1e-15)
    assert np.isfinite(batch.directions).all() and np.isfinite(batch.internal).all()


def test_nearly_degenerate_geometry_stays_finite_and_continuous():
    # Lines approaching parallel: the centre converges to one of the two half-strip limits.
    # Either half-strip circle is a limit, depending on the side the lines tilt to.
    pts = np.array([[-0.05, 0.012, 0.0], [0.05, -0.008, 0.0], [0.01, -0.04, 0.0]])
    limit = incircle_grasp(Contacts(pts, [[1, 0, 0], [-1, 0, 0], [0, 1, 0]], 0.5)).centre
    halves = [np.array([0.01 + s * 0.01, 0.002, 0.0]) for s in (1, -1)]
    tilts = set()
    for eps in (1e-3, 1e-6, 1e-8, 1e-10, 1e-14):
        for sgn in (1, -1):
            res = incircle_grasp(Contacts(pts, [[1, 0, 0], [-1, sgn * eps, 0], [0, 1, 0]], 0.5))
            assert all_finite(res)
            assert equilibrium_residual(Contacts(pts, np.eye(3), 0.5), res.internal) <= 1e-9
            gap = [np.linalg.norm(res.centre - h) for h in halves]
            if eps <= 1e-6:
                assert min(gap) <= 100 * eps
                tilts.add(int(np.argmin(gap)))
            if eps <= 1e-10:
                np.testing.assert_allclose(res.centre, limit, atol=1e-9)
    assert tilts == {0, 1}
    # Lines approaching concurrency: the incircle shrinks continuously to the common point.
    t = np.deg2rad([0.0, 120.0, 240.0])
    radial = np.c_[np.cos(t), np.sin(t), np.zeros(3)]
    for eps in (1e-4, 1e-8, 1e-12):
        nrm = -radial + [[0, eps, 0], [0, 0, 0], [0, 0, 0]]
        res = incircle_grasp(Contacts(0.05 * radial, nrm, 0.5))
        assert res.radius < 0.05 * 2 * eps and np.linalg.norm(res.centre) < 0.05 * 4 * eps


# ---------------------------------------------------------------- scalar and batch agree


def _mixed_batch(rng, size=400):
    pts = rng.normal(size=(size, 3, 3))
    nrm = -pts + 0.6 * rng.normal(size=(size, 3, 3))
    cases = list(_degenerate_cases().values())
    box = (
        np.array([[-0.05, 0.012, 0.0], [0.05, -0.008, 0.0], [0.01, -0.04, 0.0]]),
        np.array([[1.0, 0, 0], [-1, 0, 0], [0, 1, 0]]),
    )
    t = np.deg2rad([0.0, 120.0, 240.0])
    radial = np.c_[np.cos(t), np.sin(t), np.zeros(3)]
    extra = [(p, n) for p, n, _ in cases] + [
        box,
        (radial, -radial),
        (box[0][[2, 0, 1]], box[1][[2, 0, 1]]),
        (np.array([[0.0, 0, 0], [0.1, 0, 0], [0, 0.1, 0]]), np.array([[1.0, 1, 0], [-1, 0, 0], [0, -1, 0]])),
    ]
    for k, (p, n) in enumerate(extra):
        pts[k], nrm[k] = p, n
    return pts, nrm


def test_batch_matches_scalar_on_random_and_degenerate_grasps():
    rng = np.random.default_rng(6)
    pts, nrm = _mixed_batch(rng)
    mu = rng.uniform(0.2, 1.2, size=(len(pts), 3))
    batch = incircle_grasp_batch(pts, nrm, mu)
    assert len(batch) == len(pts)
    codes = set()
    for b in range(len(pts)):
        res = incircle_grasp(Contacts(pts[b], nrm[b], mu[b]))
        scale = 1 + np.abs(pts[b]).max()
        np.testing.assert_allclose(batch.centre[b], res.centre, atol=1e-12 * scale)
        np.testing.assert_allclose(batch.internal[b], res.internal, atol=1e-12)
        np.testing.assert_allclose(batch.directions[b], res.directions, atol=1e-12)
        np.testing.assert_allclose(batch.barycentric[b], res.barycentric, atol=1e-12)
        np.testing.assert_allclose(batch.radius[b], res.radius, atol=1e-12 * scale)
        assert batch.reason_code[b] == res.reason_code and batch.reason(b) == res.reason
        assert batch.feasible[b] == res.feasible
        codes.add(res.reason_code)
    assert np.isfinite(batch.centre).all() and np.isfinite(batch.internal).all()
    assert {
        0,
        code_of("the three contacts are collinear"),
        code_of("the three projected"),
        code_of("the grasp centre coincides with contact 0"),
    } <= codes
    assert any(
        code_of(
            "no sign of g keeps the internal forces in their cones: with the better sign, "
            "the force at contact 0 pulls"
        )
        <= c
        for c in codes
    )


def test_batch_spans_several_blocks_and_broadcasts_mu():
    rng = np.random.default_rng(7)
    pts = rng.normal(size=(9000, 3, 3))
    nrm = -pts + 0.4 * rng.normal(size=(9000, 3, 3))
    mu3 = np.array([0.3, 0.6, 0.9])
    full = incircle_grasp_batch(pts, nrm, np.tile(mu3, (9000, 1)))
    per_finger = incircle_grasp_batch(pts, nrm, mu3)
    np.testing.assert_array_equal(full.reason_code, per_finger.reason_code)
    np.testing.assert_array_equal(full.internal, per_finger.internal)
    for b in (0, 4095, 4096, 8191, 8192, 8999):
        res = incircle_grasp(Contacts(pts[b], nrm[b], mu3))
        np.testing.assert_allclose(full.centre[b], res.centre, atol=1e-12)
        assert full.reason_code[b] == res.reason_code
    scalar_mu = incircle_grasp_batch(pts, nrm, 0.6)
    assert scalar_mu.feasible.sum() > 0


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"points": np.zeros((4, 3))}, r"points must have shape \(B, 3, 3\)"),
        ({"normals": np.ones((2, 3, 3))}, r"normals must have the shape of points"),
        ({"points": "abc"}, "points must be"),
        ({"mu": -0.1}, r"mu\[0, 0\] must be finite and > 0"),
        ({"mu": [0.5, 0.5]}, "mu must be a scalar"),
        ({"mu": np.array([[0.5, 0.5, np.nan]] * 5)}, r"mu\[0, 2\]"),
    ],
)
def test_batch_rejects_bad_input(kwargs, match):
    points = np.random.default_rng(0).normal(size=(5, 3, 3))
    args = {"points": points, "normals": np.ones((5, 3, 3)), "mu": 0.5}
    args.update(kwargs)
    with pytest.raises(GraspError, match=match):
        incircle_grasp_batch(args["points"], args["normals"], args["mu"])


def test_batch_names_the_bad_index():
    pts = np.random.default_rng(0).normal(size=(5, 3, 3))
    nrm = np.ones((5, 3, 3))
    bad = pts.copy()
    bad[3, 1, 2] = np.inf
    with pytest.raises(GraspError, match=r"points\[3, 1\] is not finite"):
        incircle_grasp_batch(bad, nrm, 0.5)
    nrm[2, 0] = 0.0
    with pytest.raises(GraspError, match=r"normals\[2, 0\] is zero"):
        incircle_grasp_batch(pts, nrm, 0.5)
    nrm[2, 0] = np.nan
    with pytest.raises(GraspError, match=r"normals\[2, 0\] is not finite"):
        incircle_grasp_batch(pts, nrm, 0.5)


def test_scalar_rejects_wrong_input():
    with pytest.raises(GraspError, match="exactly 3 contacts, got 2"):
        incircle_grasp(Contacts(np.eye(3)[:2], np.eye(3)[:2], 0.5))
    with pytest.raises(GraspError, match="exactly 3 contacts, got 4"):
        incircle_grasp(Contacts(np.r_[np.eye(3), [[1, 1, 1]]], np.ones((4, 3)), 0.5))
    with pytest.raises(GraspError, match=r"must be a graspopt\.Contacts"):
        incircle_grasp(np.eye(3))


def test_results_are_frozen():
    res = incircle_grasp(Contacts(np.eye(3), -np.eye(3) + 1 / 3, 0.5))
    with pytest.raises(AttributeError):
        res.centre = np.zeros(3)
    with pytest.raises(ValueError, match="read-only"):
        res.internal[0, 0] = 1.0


# ---------------------------------------------------------------- section 3.2: fingertip forces


def _held_cylinder():
    t = np.deg2rad([90.0, 210.0, 330.0])
    radial = np.c_[np.cos(t), np.sin(t), np.zeros(3)]
    return Contacts(0.03 * radial + [0.0, 0.0, 0.1], -radial, 0.6)


def test_fingertip_forces_balance_the_wrench_and_split_into_orthogonal_parts():
    c = _held_cylinder()
    res = incircle_grasp(c)
    w = np.array([0.1, -0.2, -0.98, 0.01, 0.002, -0.003])
    for g in (0.0, 1.5, 7.0):
        f = res.forces(w, g)
        np.testing.assert_allclose(grasp_matrix(c.points) @ f.ravel(), -w, atol=1e-12)
        fm = res.forces(w, 0.0)
        np.testing.assert_allclose(f - fm, g * res.internal, atol=1e-12)
        assert abs(fm.ravel() @ res.internal.ravel()) <= 1e-12  # no internal component in f_m
    # The moment reference point moves the wrench's moment, not the physics.
    o = np.array([0.0, 0.0, 0.1])
    w_o = w.copy()
    w_o[3:] = w[3:] - np.cross(o, w[:3])
    np.testing.assert_allclose(res.forces(w_o, 2.0, origin=o), res.forces(w, 2.0), atol=1e-12)
    with pytest.raises(GraspError, match="finite"):
        res.forces(w, math.nan)


def test_intensity_interval_matches_dense_sampling_of_g():
    c = _held_cylinder()
    res = incircle_grasp(c)
    w = np.array([0.0, 0.0, -2.0, 0.0, 0.0, 0.0])  # 2 N along the cylinder's axis
    iv = res.intensity_interval(w)
    # Friction must lift 2 N with mu = 0.6: g * 0.6 * (sum of normal parts) >= 2.
    assert iv.lo > 0 and iv.hi == math.inf
    assert iv.lo_binding.startswith("friction cone at contact")
    gs = np.linspace(0.0, 3 * iv.lo, 3001)
    inside = np.array([c.in_cone(res.forces(w, g), tol=0.0).all() for g in gs])
    step = gs[1] - gs[0]
    assert (inside == (gs >= iv.lo)).sum() >= len(gs) - 1  # at most the sample at the boundary differs
    assert inside[gs >= iv.lo + step].all() and not inside[gs <= iv.lo - step].any()
    # Symmetric grasp: each contact carries a third of the load; the bound is analytic.
    normal_sum = np.linalg.norm(res.internal, axis=1).sum()
    assert iv.lo == pytest.approx(2.0 / (0.6 * normal_sum), rel=1e-9)


def test_infeasible_grasp_has_an_empty_interval_with_its_reason():
    t = np.deg2rad([0.0, 50.0, 100.0])
    radial = np.c_[np.cos(t), np.sin(t), np.zeros(3)]
    res = incircle_grasp(Contacts(0.05 * radial, -radial, 0.2))
    iv = res.intensity_interval(np.zeros(6))
    assert iv.empty and res.reason in iv.reason
    with pytest.raises(GraspError, match="empty"):
        iv.choose("min")


def test_all_pairs_of_fingers_give_the_same_centre_in_any_order():
    # A concrete permutation check on a known asymmetric grasp (hypothesis covers the rest).
    pts = np.array([[0.03, 0.0, 0.0], [-0.01, 0.025, 0.005], [-0.015, -0.02, -0.004]])
    nrm = -pts + [[0.0, 0.01, 0.0], [0.005, 0.0, 0.0], [0.0, 0.0, 0.01]]
    ref = incircle_grasp(Contacts(pts, nrm, 0.5))
    for perm in itertools.permutations(range(3)):
        res = incircle_grasp(Contacts(pts[list(perm)], nrm[list(perm)], 0.5))
        np.testing.assert_allclose(res.centre, ref.centre, atol=1e-15)


# ---------------------------------------------------------------- rules: signed and paper


def _thumb_against_two_fingers(mu=0.5):
    """The issue's case: thumb at (0, -30, 0) mm pushing +y; fingers at (-+9, 30, 0) mm whose
    normals point at (0, -60, 0) mm. The three normal lines meet at (0, -60, 0) mm, outside the
    contact triangle (beyond the thumb)."""
    pts = np.array([[0.0, -30.0, 0.0], [-9.0, 30.0, 0.0], [9.0, 30.0, 0.0]]) * 1e-3
    meet = np.array([0.0, -60.0, 0.0]) * 1e-3
    nrm = np.array([[0.0, 1.0, 0.0], meet - pts[1], meet - pts[2]])
    return Contacts(pts, nrm, mu), meet


def test_thumb_against_two_fingers_is_a_perfect_squeeze_under_the_signed_rule():
    c, meet = _thumb_against_two_fingers()
    res = incircle_grasp(c)  # rule="signed" is the default
    assert res.rule == "signed" and res.feasible and res.reason is None
    np.testing.assert_allclose(res.centre, meet, atol=1e-15)
    # Every internal force lies along its normal (angle below 1e-9 rad), pushing.
    cos = np.einsum("ij,ij->i", res.internal, c.normals) / np.linalg.norm(res.internal, axis=1)
    assert np.all(np.arccos(np.clip(cos, -1.0, 1.0)) <= 1e-9)
    np.testing.assert_allclose(res.cone_margin, math.atan(0.5), atol=1e-9)
    # By hand: the thumb carries the largest force (1); y-balance 1 = 2 f cos(phi) with
    # tan(phi) = 9 / 90, so each finger pushes sqrt(8181) / 180.
    np.testing.assert_allclose(
        np.linalg.norm(res.internal, axis=1), [1.0, *[math.sqrt(8181) / 180] * 2], rtol=1e-12
    )
    # Eq. (4) by hand: F_1 = f12 e12 - f31 e31 = (0, 1) gives f12 = f31 = |r12| / 120; then
    # F_2 = f23 e23 - f12 e12 = (f23 + 9/120, -1/2) along (9, -90) gives f23 = -1/40 (the
    # fingers' edge in tension).
    edge = math.hypot(9.0, 60.0)
    np.testing.assert_allclose(res.edge_components, [edge / 120, -0.025, edge / 120], rtol=1e-12)
    assert equilibrium_residual(c, res.internal) <= 1e-12
    # The squeeze is g > 0 of the reported forces: the raw family beta_i (G - r_i) had g < 0.
    raw = res.barycentric[:, None] * (res.centre - c.points)
    assert np.all(np.einsum("ij,ij->i", raw, res.internal) < 0)
    batch = incircle_grasp_batch(c.points[None], c.normals[None], 0.5)
    assert batch.feasible[0]
    np.testing.assert_allclose(batch.internal[0], res.internal, atol=1e-12)


def test_thumb_against_two_fingers_fails_the_paper_rule_at_the_thumbs_cone():
    c, _ = _thumb_against_two_fingers()
    res = incircle_grasp(c, rule="paper")
    assert res.rule == "paper" and not res.feasible
    # G is behind the thumb: the direction from the thumb to G is -y, opposite its normal.
    assert res.reason_code == code_of("the grasp centre lies outside the friction cone of contact 0")
    assert "pull" not in res.reason
    np.testing.assert_allclose(res.directions[0], [0.0, -1.0, 0.0], atol=1e-12)
    assert res.barycentric[0] > 1 and (res.barycentric[1:] < 0).all()  # outside the triangle too
    batch = incircle_grasp_batch(c.points[None], c.normals[None], 0.5, rule="paper")
    assert batch.reason(0) == res.reason


def test_paper_rule_names_the_triangle_when_G_is_inside_every_cone():
    # Every normal points at (0, 120) mm, beyond the fingers: G is inside every cone (e_iG along
    # each normal) but outside the triangle, so forces pointing at G cannot balance.
    pts = np.array([[0.0, -30.0, 0.0], [-9.0, 30.0, 0.0], [9.0, 30.0, 0.0]]) * 1e-3
    meet = np.array([0.0, 120.0, 0.0]) * 1e-3
    nrm = meet - pts  # every e_iG along its normal: G inside every cone
    c = Contacts(pts, nrm, 0.3)
    paper = incircle_grasp(c, rule="paper")
    np.testing.assert_allclose(paper.centre, meet, atol=1e-15)
    # beta_0 < 0: G lies beyond the edge opposite the thumb (the fingers' edge).
    assert paper.barycentric[0] < 0
    assert paper.reason_code == code_of(
        "the grasp centre lies outside the contact triangle, beyond the edge opposite contact 0"
    )
    # Signed: with g > 0 the thumb pulls, with g < 0 both fingers pull: infeasible either way,
    # and the better sign (one pulling finger is the thumb) is named.
    signed = incircle_grasp(c)
    assert not signed.feasible and "pulls" in signed.reason


def test_sphere_grasp_is_the_same_under_both_rules():
    t = np.deg2rad([0.0, 120.0, 240.0])
    radial = np.c_[np.cos(t), np.sin(t), np.zeros(3)]
    c = Contacts(0.04 * radial, -radial, 0.3)
    paper, signed = incircle_grasp(c, rule="paper"), incircle_grasp(c, rule="signed")
    assert paper.feasible and signed.feasible
    np.testing.assert_allclose(paper.internal, signed.internal, atol=1e-15)
    np.testing.assert_allclose(paper.internal, -radial, atol=1e-12)


@SETTINGS
@given(grasps())
def test_paper_feasible_implies_signed_feasible_with_the_same_forces(contacts):
    assume(is_generic(contacts))
    paper, signed = incircle_grasp(contacts, rule="paper"), incircle_grasp(contacts, rule="signed")
    if paper.feasible:
        assert signed.feasible
        np.testing.assert_allclose(signed.internal, paper.internal, atol=1e-12)
        assert (paper.barycentric >= -1e-12).all()
        cos_e = np.einsum("ij,ij->i", contacts.normals, paper.directions)
        assert (cos_e >= 1.0 / np.sqrt(1.0 + contacts.mu**2) - 1e-9).all()  # G inside every cone
    if signed.feasible:
        assert contacts.in_cone(signed.internal, tol=1e-9).all()
        assert (contacts.normal_forces(signed.internal) >= -1e-12).all()
    else:
        # Neither sign keeps all forces in their cones.
        for s in (1.0, -1.0):
            assert not contacts.in_cone(s * signed.internal, tol=-1e-9).all()


def test_batch_matches_scalar_under_the_paper_rule():
    rng = np.random.default_rng(8)
    pts, nrm = _mixed_batch(rng, size=300)
    batch = incircle_grasp_batch(pts, nrm, 0.6, rule="paper")
    for b in range(len(pts)):
        res = incircle_grasp(Contacts(pts[b], nrm[b], 0.6), rule="paper")
        assert batch.reason_code[b] == res.reason_code
        np.testing.assert_allclose(batch.internal[b], res.internal, atol=1e-12)
        np.testing.assert_allclose(batch.cone_margin[b], res.cone_margin, atol=1e-12)
        np.testing.assert_allclose(batch.edge_components[b], res.edge_components, atol=1e-12)
        np.testing.assert_allclose(batch.plane_normal[b], res.plane_normal, atol=1e-12)


def test_unknown_rule_or_centre_is_a_grasp_error():
    c, _ = _thumb_against_two_fingers()
    with pytest.raises(GraspError, match="rule must be one of"):
        incircle_grasp(c, rule="strict")
    with pytest.raises(GraspError, match="centre must be one of"):
        incircle_grasp_batch(c.points[None], c.normals[None], 0.5, centre="middle")


# ---------------------------------------------------------------- the best centre


def _grid_worst_margin(contacts, rule, centre, half_width, n):
    """Dense search: the worst margin of the internal forces through each grid point of the plane
    (both signs of g under "signed"; forces pointing at the point, inside the triangle, under
    "paper"), as ``(best value, best point)``. Independent of the library: barycentric
    coordinates by least squares, angles by arccos."""
    _, u, v = plane_frame(contacts.points)
    s = np.linspace(-half_width, half_width, n)
    X = centre + s[:, None, None] * u + s[None, :, None] * v
    X = X.reshape(-1, 3)
    beta = np.c_[X, np.ones(len(X))] @ np.linalg.pinv(np.vstack([contacts.points.T, np.ones(3)])).T
    worst = np.full(len(X), -np.inf)
    alpha = np.arctan(contacts.mu)
    for sign in (1.0,) if rule == "paper" else (1.0, -1.0):
        forces = sign * beta[:, :, None] * (X[:, None, :] - contacts.points[None])
        size = np.linalg.norm(forces, axis=2)
        cos = np.einsum("kij,ij->ki", forces, contacts.normals) / size
        worst = np.maximum(worst, (alpha - np.arccos(np.clip(cos, -1, 1))).min(axis=1))
    if rule == "paper":
        worst[(beta < 0).any(axis=1)] = -np.inf
    k = int(np.argmax(worst))
    return worst[k], X[k]


@pytest.mark.parametrize("rule", ["signed", "paper"])
def test_best_centre_matches_a_dense_grid_search(rule):
    # A lopsided grasp whose incentre is poor, with normals tilted out of the plane.
    pts = np.array([[0.03, 0.0, 0.0], [-0.02, 0.03, 0.0], [-0.025, -0.02, 0.0]])
    nrm = np.array([[-1.0, 0.35, 0.15], [0.45, -1.0, -0.1], [0.9, 1.0, 0.2]])
    c = Contacts(pts, nrm, 0.6)
    best = incircle_grasp(c, rule=rule, centre="best")
    inc = incircle_grasp(c, rule=rule)
    assert best.centre_choice == "best" and not best.centre_at_infinity
    assert (np.linalg.norm(best.internal, axis=1) > 0.05).all()  # an optimum with three forces
    value = best.cone_margin.min()
    np.testing.assert_allclose(c.angular_margin(best.internal), best.cone_margin, atol=1e-12)
    assert equilibrium_residual(c, best.internal) <= 1e-12
    # The internal force lines meet at the reported centre.
    for i in range(3):
        direction = best.internal[i] / np.linalg.norm(best.internal[i])
        assert line_distance(best.centre, c.points[i], direction) <= 1e-12
    # Coarse grid over the neighbourhood of the contacts, then a fine grid around its best point.
    _, point = _grid_worst_margin(c, rule, c.points.mean(axis=0), 0.2, 801)
    fine, point = _grid_worst_margin(c, rule, point, 0.002, 401)
    assert fine <= value + 1e-9  # the search is exact: no grid point beats it
    assert np.degrees(value - fine) <= 0.05
    assert value > inc.cone_margin.min() + np.radians(0.2)  # and it is an improvement here


def test_best_centre_of_parallel_normals_lies_at_infinity():
    # Two fingers on a box face pushing +y at x = -+0.02, a thumb opposite at x = 0.005 pushing
    # -y: parallel normal lines, no incircle. The best internal forces are along the normals
    # (margin atan(mu)), with the lever rule's magnitudes: f1 = 0.015 / 0.04 f3, f2 = 0.025 / 0.04 f3.
    pts = np.array([[-0.02, 0.0, 0.0], [0.02, 0.0, 0.0], [0.005, 0.03, 0.0]])
    nrm = np.array([[0.0, 1.0, 0.0], [0.0, 1.0, 0.0], [0.0, -1.0, 0.0]])
    c = Contacts(pts, nrm, 0.4)
    assert incircle_grasp(c).reason_code == code_of("the three projected normal lines are parallel")
    best = incircle_grasp(c, centre="best")
    assert best.feasible and best.centre_at_infinity
    np.testing.assert_allclose(best.cone_margin, math.atan(0.4), atol=1e-9)
    np.testing.assert_allclose(best.internal, [[0, 0.375, 0], [0, 0.625, 0], [0, -1.0, 0]], atol=1e-9)
    assert all_finite(best)


def test_best_centre_search_makes_every_finger_squeeze_and_keeps_an_idle_incentre():
    # Contacts 0 and 1 face each other along x; contact 2's normal is 80 degrees out of the plane
    # with mu = 0.3: no in-plane force fits its cone. The search never idles a finger (each carries
    # at least 5 % of the total normal force), but the incentre does: it is the midpoint of 0-1
    # (beta_2 = 0), a two-finger squeeze the paper's method accepts with margin atan(mu) at the
    # idle finger. The best centre is never worse than the incentre, so it is that incentre.
    pts = np.array([[-0.03, 0.0, 0.0], [0.03, 0.0, 0.0], [0.0, 0.04, 0.0]])
    tilt = np.radians(80)
    nrm = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.0, -math.cos(tilt), math.sin(tilt)]])
    c = Contacts(pts, nrm, 0.3)
    for rule in ("signed", "paper"):
        inc = incircle_grasp(c, rule=rule)
        assert inc.feasible and np.allclose(inc.barycentric, [0.5, 0.5, 0.0])
        assert (inc.internal[2] == 0).all()
        best = incircle_grasp(c, rule=rule, centre="best")
        assert best.feasible
        np.testing.assert_allclose(best.internal, inc.internal, atol=1e-12)
        np.testing.assert_allclose(best.cone_margin, math.atan(0.3), atol=1e-12)
    # Moved off the line of 0-1, the incentre loads contact 2, and no centre fits its cone: the
    # best centre is infeasible, naming a contact of the worst margin (contact 2's cap,
    # atan(0.3) - 80 deg, which the search spreads to contact 0).
    c = Contacts(pts, [nrm[0], [-1.0, 0.2, 0.0], nrm[2]], 0.3)
    assert not incircle_grasp(c).feasible
    best = incircle_grasp(c, centre="best")
    assert not best.feasible and best.reason.startswith("no self-balancing internal force")
    k = int(best.reason[-1])
    assert best.cone_margin[k] == pytest.approx(best.cone_margin.min())
    assert best.cone_margin.min() == pytest.approx(math.atan(0.3) - tilt, abs=1e-8)
    # Tilted only 10 degrees, contact 2 fits its cone: the search beats the incentre (worst margin
    # 0.1027 rad at contact 2) with every finger squeezing its share.
    c = Contacts(
        pts, [nrm[0], [-1.0, 0.2, 0.0], [0.0, -math.cos(np.radians(10)), math.sin(np.radians(10))]], 0.3
    )
    inc, best = incircle_grasp(c), incircle_grasp(c, centre="best")
    assert inc.feasible and best.feasible
    assert best.cone_margin.min() > inc.cone_margin.min() + 0.01
    normal = c.normal_forces(best.internal)
    assert (normal >= 0.05 * normal.sum() - 1e-12).all()


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 2**32 - 1), st.sampled_from(["signed", "paper"]))
def test_best_centre_is_never_worse_than_the_incentre(seed, rule):
    # 8 batches of 500 random grasps (4,000 in all): scattered contacts, normals towards the
    # centroid plus noise, mixed friction.
    rng = np.random.default_rng(seed)
    pts = rng.normal(size=(500, 3, 3)) * rng.uniform(0.01, 1.0, size=(500, 1, 1))
    nrm = -(pts - pts.mean(axis=1, keepdims=True)) / np.abs(pts).max(axis=(1, 2))[:, None, None]
    nrm = nrm + rng.normal(scale=0.6, size=nrm.shape)
    mu = rng.uniform(0.2, 1.2, size=(500, 3))
    inc = incircle_grasp_batch(pts, nrm, mu, rule=rule)
    best = incircle_grasp_batch(pts, nrm, mu, rule=rule, centre="best")
    # Every grasp whose incentre has internal forces the rule admits (paper: G inside the triangle),
    # whatever share each finger carries: the margin is the same function of the forces for both.
    unit = nrm / np.linalg.norm(nrm, axis=2, keepdims=True)
    has_forces = np.linalg.norm(inc.internal, axis=2).max(axis=1) > 0
    if rule == "paper":
        has_forces &= (inc.barycentric >= 0).all(axis=1)
    assert has_forces.sum() >= 100
    normal = np.einsum("bij,bij->bi", inc.internal, unit)
    thin = has_forces & ~(normal >= 0.05 * normal.sum(axis=1, keepdims=True)).all(axis=1)
    assert thin.sum() >= 5  # incentres below the search's 5 % share are among them
    assert (best.cone_margin.min(axis=1)[has_forces] >= inc.cone_margin.min(axis=1)[has_forces] - 1e-12).all()
    assert (best.feasible | ~inc.feasible).all()
    # The best forces balance, and their margins are those of the reported forces.
    G = np.stack([grasp_matrix(p) for p in pts[:50]])
    residual = np.einsum("bij,bj->bi", G, best.internal[:50].reshape(50, 9))
    assert np.abs(residual).max() <= 1e-12 * np.abs(pts).max()
    some = np.flatnonzero(np.linalg.norm(best.internal, axis=2).max(axis=1) > 0)[:20]
    for b in some:
        np.testing.assert_allclose(
            Contacts(pts[b], nrm[b], mu[b]).angular_margin(best.internal[b]), best.cone_margin[b], atol=1e-9
        )
    # A best centre other than the incentre comes from the search: every finger carries its share
    # (to rounding relative to the total: seed 4 puts one at 5 % less 1.3e-12 of it).
    found = np.flatnonzero(best.feasible)
    shares = np.einsum("bij,bij->bi", best.internal[found], unit[found])
    total = shares.sum(axis=1, keepdims=True)
    squeezed = (shares >= (0.05 - 1e-10) * total).all(axis=1)
    incentre = np.abs(best.internal[found] - inc.internal[found]).max(axis=(1, 2)) <= 1e-12
    assert (squeezed | incentre).all()


def test_solve_passes_rule_and_centre_through():
    from graspopt import GraspProblem, solve

    c, _ = _thumb_against_two_fingers()
    w = np.array([0.3, -0.2, 0.0, 0.0, 0.0, 0.002])  # an in-plane load, about the world origin
    problem = GraspProblem(c, w)
    paper = solve(problem, "incircle", rule="paper", policy="min")
    expected = INCIRCLE_REASONS[code_of("the grasp centre lies outside the friction cone of contact 0")]
    assert not paper.feasible and paper.reason == expected
    for centre in ("incentre", "best"):
        sol = solve(problem, "incircle", rule="signed", centre=centre, policy="min")
        assert sol.feasible and sol.extras["grasp"].centre_choice == centre
        np.testing.assert_allclose(grasp_matrix(c.points) @ sol.forces.ravel(), -w, atol=1e-12)
        assert c.in_cone(sol.forces, tol=1e-9).all()
        # The smallest intensity that holds puts one force on its cone's surface.
        assert c.angular_margin(sol.forces).min() == pytest.approx(0.0, abs=1e-9)
