"""Regressions of issue 18: confident wrong answers and raw exceptions, one test per finding.

Each test states the physics it checks (an equilibrium residual, a cone violation, agreement with
a second solver or a closed form) and failed on the code before its fix.
"""

from __future__ import annotations

import math
import threading

import numpy as np
import pytest
from finger_problems import one_finger_per_contact

import graspopt as gp
from graspopt import metrics


def ring_problem(n: int, seed: int = 0, scale: float = 1.0, mu: float = 0.6, torques: bool = False):
    """``n`` contacts around a 5 cm ring with inward, tilted normals and a 0.2 kg weight (times
    ``scale``) with a small moment; with ``torques``, one 3-joint finger per contact (0.6 N m)."""
    rng = np.random.default_rng(seed)
    angles = 2 * np.pi * np.arange(n) / n + rng.uniform(-0.2, 0.2, n)
    points = 0.05 * np.c_[np.cos(angles), np.sin(angles), rng.uniform(-0.3, 0.3, n)]
    contacts = gp.Contacts(points, -points * [1.0, 1.0, 0.3], mu)
    wrench = scale * np.r_[0.0, 0.0, -0.2 * 9.81, 0.01 * rng.normal(size=3)]
    if not torques:
        return gp.GraspProblem(contacts, wrench)
    return one_finger_per_contact(contacts, wrench, rng)


def assert_valid(solution, rel: float = 1e-6):
    """A feasible solution balances its load and stays in its cones, relative to the load."""
    assert solution.feasible, solution.reason
    assert np.isfinite(solution.forces).all()
    # In units of the load (its largest component), so that a 1e300 N load's norms stay finite.
    problem = solution.problem
    scale = max(1.0, float(np.abs(problem.wrench).max()))
    f = solution.forces / scale
    assert np.linalg.norm(problem.G @ f.ravel() + problem.wrench / scale) <= rel
    normal = np.einsum("ij,ij->i", f, problem.contacts.normals)
    tangential = np.linalg.norm(f - normal[:, None] * problem.contacts.normals, axis=1)
    assert (tangential - problem.contacts.mu * normal).max() <= rel


# ------------------------------------------------------------------ 1: cvxpy options leak


def test_cvxpy_options_do_not_leak_into_later_calls():
    """Before: after tol=1e3 the next default call on another problem of the same shape returned
    an optimum 22 % above the truth; after max_iter=1 every later call failed. A tolerance looser
    than the accuracy every answer is checked to is now refused outright (it gave a 0.8 N cone
    violation as feasible itself)."""
    first, second = ring_problem(3, seed=0, torques=True), ring_problem(3, seed=1, torques=True)
    truth = gp.solve(second, "socp", backend="clarabel")
    before = gp.solve(second, "socp", backend="cvxpy")
    with pytest.raises(gp.GraspError, match=r"tol must be in \(0, 1e-06\]"):
        gp.solve(first, "socp", backend="cvxpy", tol=1e3)
    for option in ({"max_iter": 1}, {"time_limit": 1e-9}):
        with pytest.raises(gp.SolverError):
            gp.solve(first, "socp", backend="cvxpy", **option)
        later = gp.solve(second, "socp", backend="cvxpy")
        assert_valid(later)
        assert later.objective == pytest.approx(truth.objective, rel=1e-6)
        # Not even the last bits depend on the model's history (cvxpy updated its old solver).
        assert later.forces.tobytes() == before.forces.tobytes()


@pytest.mark.parametrize("objective", ["min_norm", "min_max_normal"])
def test_loose_backend_options_never_give_a_wrong_feasible_answer(objective):
    """Before: OSQP stopped after one iteration at eps_abs=100 and its forces, 0.6 N outside a
    cone, came back feasible=True. Every feasible answer is now checked against the exact cones
    and limits (ForceSolution.verified): such a solve is a SolverError naming the violation."""
    problem = ring_problem(4, seed=0, torques=True)
    loose = {"eps_abs": 100.0, "eps_rel": 100.0, "polish": False, "max_iter": 1}
    with pytest.raises(gp.SolverError, match="inaccurate solve"):
        gp.solve(problem, "qp", backend="osqp", objective=objective, **loose)
    tight = gp.solve(problem, "qp", backend="osqp", objective=objective)
    assert_valid(tight)
    assert tight.violation() <= gp.problem.ACCURACY


def test_a_normal_force_limit_beyond_resolution_is_refused(paper_fingertip_grasp):
    """Before: normal_force_limit=1e12 on a 0.16 N-scale problem came back AlmostSolved and
    feasible, 1.6e-6 N outside a cone; 1e300 gave a NumericalError."""
    hand, q, contacts, wrench = paper_fingertip_grasp
    problem = gp.GraspProblem(contacts, wrench, hand=hand, q=q)
    for limit in (1e12, 1e300):
        with pytest.raises(gp.GraspError, match=r"normal_force_limit must be at most 1e\+06 times"):
            gp.solve(problem, "socp", normal_force_limit=limit)
    bounded = gp.solve(problem, "socp", normal_force_limit=1e3 * problem.force_scale)
    assert bounded.objective == pytest.approx(gp.solve(problem, "socp").objective, rel=1e-6)


# ------------------------------------------------------------------ 4: Hand thread safety


# Every solver path: the direct Clarabel, cvxpy's per-thread DPP models, DAQP, OSQP through
# qpsolvers, the incircle method.
THREADED_METHODS = (
    ("socp", {}),
    ("socp", {"backend": "cvxpy"}),
    ("qp", {}),
    ("qp", {"backend": "osqp"}),
    ("incircle", {}),
)


def test_hand_and_solvers_under_eight_threads_equal_sequential_bitwise(paper_fingertip_grasp):
    """One Hand shared by 8 threads, switching every microsecond, gives bitwise the sequential
    torques, Jacobians, tips, problems and solver forces. Before: 4-14 of 1600 calls read another
    thread's kinematics (the issue saw 8-18 % wrong with the default switch interval)."""
    import sys

    hand, q0, contacts, wrench = paper_fingertip_grasp
    rng = np.random.default_rng(7)
    lo, hi = hand.model.lowerPositionLimit, hand.model.upperPositionLimit
    count = 1600
    configs = np.clip(q0 + 0.05 * rng.normal(size=(count, q0.size)), lo, hi)
    points = contacts.points + 0.001 * rng.normal(size=(count, 3, 3))
    ones = np.ones((3, 3))

    def work(i):
        q, p = configs[i], points[i]
        out = [hand.joint_torques(q, p, ones), hand.fingertip_positions(q)]
        out.append(np.array(hand.contact_jacobians(q, p)))
        if i % 16 == 0:
            problem = gp.GraspProblem(contacts, wrench, hand=hand, q=q)
            out += [problem.jacobian_t, problem.gravity]
            out += [gp.solve(problem, method, **options).forces for method, options in THREADED_METHODS]
        return [np.array(a, copy=True) for a in out]

    sequential = [work(i) for i in range(count)]
    results: list = [None] * count
    barrier = threading.Barrier(8)

    def worker(k):
        barrier.wait()
        for i in range(k, count, 8):
            results[i] = work(i)

    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)
    try:
        threads = [threading.Thread(target=worker, args=(k,)) for k in range(8)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    finally:
        sys.setswitchinterval(interval)
    wrong = [
        i
        for i in range(count)
        if any(a.tobytes() != b.tobytes() for a, b in zip(results[i], sequential[i], strict=True))
    ]
    assert not wrong, f"{len(wrong)} of {count} calls differ from sequential"


# ------------------------------------------------------------------ 5: normals overflow


@pytest.mark.parametrize("magnitude", [1e200, 1e308, 1e-11])
def test_huge_or_small_normals_normalise_without_overflow(magnitude):
    """Before: normals of norm above ~1e154 overflowed to exactly zero and the SOCP said feasible."""
    unit = ring_problem(3).contacts
    scaled = gp.Contacts(unit.points, unit.normals * magnitude, unit.mu)
    np.testing.assert_allclose(scaled.normals, unit.normals, rtol=0, atol=1e-15)
    assert np.allclose(np.linalg.norm(scaled.normals, axis=1), 1.0)


def test_normals_of_infinite_or_overflowing_norm_are_rejected():
    with pytest.raises(gp.GraspError, match="normals"):
        gp.Contacts(np.eye(3), [[np.inf, 0, 0], [0, 1, 0], [0, 0, 1]])


# ------------------------------------------------------------------ 6: Ferrari-Canny facets


def test_ferrari_canny_facets_are_bounded_with_a_clear_error():
    """Before: facets >= 256 returned 0.0, "not force closure" (a qhull topology error) on a
    force-closure grasp, 128 facets took 42 s and facets=10**6 hung in C."""
    contacts = ring_problem(3).contacts
    for facets in (metrics.MAX_FACETS + 1, 256, 10**6):
        with pytest.raises(gp.GraspError, match=r"facets.*at most"):
            metrics.ferrari_canny(contacts, facets=facets)
    many = gp.Contacts(
        np.tile(contacts.points, (2, 1)) * [[1.0, 1.0, 1.0]] * 1.01 ** np.arange(6)[:, None],
        np.tile(contacts.normals, (2, 1)),
        0.6,
    )
    with pytest.raises(gp.GraspError, match="primitive wrenches, at most"):
        metrics.ferrari_canny(many, facets=metrics.MAX_PRIMITIVE_WRENCHES // 6 + 1)


def test_ferrari_canny_converges_below_the_facet_limit():
    """Inscribed pyramids grow towards the cone: epsilon rises with the facets and settles."""
    contacts = ring_problem(3).contacts
    values = [metrics.ferrari_canny(contacts, facets=f) for f in (8, 16, 32)]
    assert values[0] > 0
    assert values[0] <= values[1] * (1 + 1e-9) <= values[2] * (1 + 1e-9)
    assert values[2] == pytest.approx(values[1], rel=0.05)


# ------------------------------------------------------------------ 7: interval inputs


@pytest.mark.parametrize("mu", [math.nan, -1.0, 0.0, math.inf])
def test_friction_interval_rejects_bad_mu(mu):
    """Before: mu=NaN or -1 gave the non-empty interval [0, inf)."""
    with pytest.raises(gp.GraspError, match="mu"):
        gp.friction_interval(np.zeros((1, 3)), [[1.0, 0, 0]], [[1.0, 0, 0]], mu)


def test_friction_interval_rejects_non_finite_forces():
    with pytest.raises(gp.GraspError, match="manipulating"):
        gp.friction_interval([[math.nan, 0, 0]], [[1.0, 0, 0]], [[1.0, 0, 0]], 0.5)


@pytest.mark.parametrize("scale", [1e-300, 1e160, 1e300])
def test_friction_interval_is_the_same_at_any_force_scale(scale):
    """Before: forces above about 1e154 N overflowed its squares (a NaN inside, an empty interval)."""
    normals = [[1.0, 0, 0], [-1.0, 0, 0]]
    manipulating = np.array([[0.0, 0.0, 0.3], [0.0, 0.0, 0.3]])
    internal = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
    expected = gp.friction_interval(manipulating, internal, normals, 0.5)
    with np.errstate(all="raise"):
        scaled = gp.friction_interval(manipulating * scale, internal * scale, normals, 0.5)
    # f = f_m + g d: g is unchanged when both scale alike; here 0.6 N of grip holds the 0.3 N.
    assert scaled.lo == pytest.approx(expected.lo, rel=1e-12) and expected.lo == pytest.approx(0.6)
    assert scaled.hi == expected.hi == math.inf


@pytest.mark.parametrize("length", [0.0, 0.5, 1e200])
def test_friction_interval_wants_unit_normals(length):
    """Before: a normal of length 1e200 overflowed the cone's quadratic (CI's fuzz warnings)."""
    with pytest.raises(gp.GraspError, match=r"normals\[0\] must be a unit vector"):
        gp.friction_interval([[0.0, 0, 0.3]], [[1.0, 0, 0]], [[length, 0, 0]], 0.5)


@pytest.mark.parametrize("tau0, tau1", [([math.nan], [1.0]), ([0.0], [math.nan]), ([math.inf], [1.0])])
def test_torque_interval_rejects_non_finite_torques(tau0, tau1):
    """Before: a NaN gave Interval(nan, nan), neither empty nor usable."""
    with pytest.raises(gp.GraspError, match="tau"):
        gp.torque_interval(tau0, tau1, [1.0])


# ------------------------------------------------------------------ 8: read-only problem arrays


def test_problem_arrays_are_read_only(paper_fingertip_grasp):
    """Before: problem.wrench[0] += 9 gave feasible=True with a 9 N equilibrium residual."""
    hand, q, contacts, wrench = paper_fingertip_grasp
    problem = gp.GraspProblem(contacts, wrench, hand=hand, q=q)
    arrays = {
        name: getattr(problem, name)
        for name in (
            "wrench",
            "G",
            "manipulating",
            "manipulating_normal",
            "internal_basis",
            "tangents",
            "jacobian_t",
            "gravity",
            "torque_limits",
            "limited_joints",
            "q",
        )
    }
    arrays.update({f"limited[{i}]": a for i, a in enumerate(problem.limited)})
    for name, array in arrays.items():
        with pytest.raises(ValueError, match="read-only"):
            array.flat[0] = 9.0
        assert not array.flags.writeable, name
    assert_valid(gp.solve(problem, "socp"))


# ------------------------------------------------------------------ 9: badly scaled problems


@pytest.mark.parametrize("scale", [1e5, 1e8, 1e-6, 1e-300, 1e300])
@pytest.mark.parametrize("method, options", [("socp", {}), ("socp", {"backend": "cvxpy"}), ("qp", {})])
def test_scaled_loads_without_limits_scale_the_solution(scale, method, options):
    """With no torque limits, k w is balanced by k f: feasible at every scale, objective times k.
    Before: Clarabel and cvxpy "proved" x1e5 and x1e8 infeasible, DAQP raised; at x1e-300 the
    objective sqrt(f . f) underflowed to 0."""
    base = gp.solve(ring_problem(3, seed=2), method, **options)
    scaled = gp.solve(ring_problem(3, seed=2, scale=scale), method, **options)
    assert_valid(scaled)
    assert scaled.objective == pytest.approx(scale * base.objective, rel=1e-5)


def test_limits_that_overflow_the_force_scale_are_refused():
    """Found by the fuzz module: a 2e-313 N load with 0.6 N m limits divided the limits by a
    subnormal force scale, inf, and cvxpy raised ValueError('Problem data contains NaN')."""
    contacts = gp.Contacts(
        np.array([[0.001, 0, 0], [0, 0.001, 0]]), np.array([[-1.0, 0, 0], [0, -1.0, 0]]), 1.0
    )
    wrench = np.array([2.2e-313] * 3 + [2.2e-316] * 3)
    with pytest.raises(gp.GraspError, match="too large for this problem's force scale"):
        one_finger_per_contact(contacts, wrench, np.random.default_rng(0))


def frictionless_triangle(mu: float):
    """Three contacts at 120 degrees in a plane, normals at the centre, an in-plane load there."""
    angles = 2 * np.pi * np.arange(3) / 3
    points = 0.04 * np.c_[np.cos(angles), np.sin(angles), np.zeros(3)]
    load = np.array([0.3, -0.1, 0.0])
    return gp.GraspProblem(gp.Contacts(points, -points, mu), np.r_[load, 0.0, 0.0, 0.0]), points, load


def test_tiny_friction_keeps_the_fingers_pushing():
    """mu = 1e-9: the forces must be (nearly) normal pushes c_i a_i, c >= 0. The least-norm such
    c is the minimum-norm solution of sum c_i a_i = -F plus the smallest t (1, 1, 1) that makes it
    non-negative (sum a_i = 0). Before: the solvers returned the pulling f_m (0.258 N), which
    violates the cones by 0.16 N, as feasible."""
    problem, points, load = frictionless_triangle(1e-9)
    a = -points / np.linalg.norm(points, axis=1, keepdims=True)
    c0 = np.linalg.lstsq(a.T[:2], -load[:2], rcond=None)[0]
    c = c0 + max(0.0, -c0.min())
    for method, options in (
        ("socp", {}),
        ("socp", {"backend": "cvxpy"}),
        ("qp", {}),
        ("socp", {"objective": "min_max_normal"}),
    ):
        solution = gp.solve(problem, method, **options)
        assert_valid(solution, rel=1e-7)
        assert problem.contacts.normal_forces(solution.forces).min() >= -1e-7
        if options.get("objective") is None:
            assert solution.objective == pytest.approx(np.linalg.norm(c), rel=1e-5)
        else:
            assert solution.objective == pytest.approx(c.max(), rel=1e-5)


# ------------------------------------------------------------------ 10: cvxpy min_max_normal


@pytest.mark.parametrize("n", [5, 6, 8])
def test_cvxpy_min_max_normal_solves_many_contacts(n):
    """Before: cvxpy+Clarabel failed numerically on 12/14 6-contact and all 8-contact problems."""
    for seed in range(3):
        problem = ring_problem(n, seed=seed)
        direct = gp.solve(problem, "socp", objective="min_max_normal")
        through_cvxpy = gp.solve(problem, "socp", objective="min_max_normal", backend="cvxpy")
        assert_valid(through_cvxpy)
        assert through_cvxpy.objective == pytest.approx(direct.objective, rel=1e-5)
        normals = problem.contacts.normal_forces(through_cvxpy.forces)
        assert normals.max() == pytest.approx(through_cvxpy.objective, rel=1e-6)


# ------------------------------------------------------------------ raw exceptions: plan


@pytest.fixture(scope="module")
def paper_hand():
    return gp.load_hand("paper")


def _meshes():
    import trimesh

    box = trimesh.creation.box(extents=(0.06, 0.05, 0.04))
    nan_box = box.copy()
    vertices = nan_box.vertices.copy()
    vertices[3, 1] = np.nan
    return {
        "empty": (trimesh.Trimesh(), "empty"),
        "NaN vertex": (trimesh.Trimesh(vertices, box.faces, process=False), "not finite"),
        "single triangle": (trimesh.Trimesh([[0, 0, 0], [0.05, 0, 0], [0, 0.05, 0]], [[0, 1, 2]]), "volume"),
        "point cloud": (trimesh.PointCloud(np.random.default_rng(0).random((50, 3)) * 0.05), "Trimesh"),
        "None": (None, "Trimesh"),
        "inverted": (trimesh.Trimesh(box.vertices, box.faces[:, ::-1]), "inside out"),
    }


@pytest.mark.parametrize("case", list(_meshes()))
def test_plan_rejects_bad_meshes(paper_hand, case):
    """Before: ValueError/AttributeError from trimesh or numpy."""
    mesh, message = _meshes()[case]
    with pytest.raises(gp.GraspError, match=message):
        gp.plan(paper_hand, mesh, use_vision=False)


@pytest.mark.parametrize(
    "field, value",
    [
        ("n_candidates", math.nan),
        ("n_candidates", 2.5),
        ("n_candidates", 10**9),
        ("n_candidates", "5"),
        ("n_placements", 0),
        ("n_placements", 1000),
        ("n_placements", 2.5),
        ("mass", "1"),
        ("mass", 1j),
        ("mu", None),
        ("mu", math.nan),
        ("seed", "a"),
        ("seed", -1),
        ("max_grasps", 2.5),
        ("max_evaluations", 0),
        ("max_evaluations", 10**9),
        ("gravity", [0, 0, 1j]),
        ("gravity", [0, 0]),
        ("noise_px", -1.0),
        ("noise_px", math.inf),
        ("method_options", "x"),
        ("use_vision", "yes"),
        ("face_budget", "a"),
        ("face_budget", 2.5),
    ],
)
def test_plan_rejects_bad_numbers_naming_the_field(paper_hand, field, value):
    """Before: TypeError from inside, or NaN/2.5/0/1000 accepted silently."""
    with pytest.raises(gp.GraspError, match=field):
        gp.plan(paper_hand, "box", **{field: value})


def test_plan_rejects_a_non_hand():
    with pytest.raises(gp.GraspError, match="hand"):
        gp.plan("paper", "box")


def test_plan_with_huge_friction_finishes_with_results(paper_hand):
    """mu = 1e9: before, a SolverError from the weight-multiple metric aborted the whole plan."""
    result = gp.plan(paper_hand, "box", use_vision=False, mu=1e9, max_grasps=1, max_evaluations=10)
    assert isinstance(result, gp.PlanResult)
    for grasp in result:
        assert_valid(grasp.solution)
        assert np.isfinite(grasp.metrics["weight_multiple"]["min"])


def test_weight_multiple_with_huge_friction_saturates(paper_fingertip_grasp):
    """With torque limits the multiple grows with mu until the torques bind, then stays: mu = 1e9
    is within 0.1 % of mu = 1e4 (and not below it). Before: Clarabel InsufficientProgress, a
    SolverError (cone rows of 1e9 against rows of 1)."""
    hand, q, contacts, _ = paper_fingertip_grasp
    multiples = []
    for mu in (1e4, 1e9):
        c = gp.Contacts(contacts.points, contacts.normals, mu)
        result = metrics.weight_multiple(c, 0.05, contacts.points.mean(axis=0), hand=hand, q=q)
        assert result["feasible"] and np.isfinite(result["multiples"]).all()
        multiples.append(result["multiples"])
    assert (multiples[1] >= multiples[0] * (1 - 1e-6)).all()
    np.testing.assert_allclose(multiples[1], multiples[0], rtol=1e-3)


# ------------------------------------------------------------------ raw exceptions: solvers


def test_pyramid_facets_budget_names_the_field_and_limit():
    """Before: facets=10**6 tried to allocate 65 TiB (MemoryError)."""
    problem = ring_problem(3)
    with pytest.raises(gp.GraspError, match=r"facets.*at most"):
        gp.solve(problem, "qp", facets=10**6)
    with pytest.raises(gp.GraspError, match="facets"):
        gp.solve(problem, "qp", facets=None)


@pytest.mark.parametrize(
    "options, error",
    [
        ({"max_iter": -1}, gp.GraspError),
        ({"eps_abs": -1.0}, gp.GraspError),
        ({"bogus": 1}, gp.GraspError),
        ({"eps_abs": "x"}, gp.GraspError),
        ({"max_iter": 1}, gp.SolverError),
    ],
)
def test_osqp_errors_are_the_packages(options, error):
    """Before: osqp's OSQPException and ValueError('Unrecognized settings') escaped."""
    with pytest.raises(error):
        gp.solve(ring_problem(3, torques=True), "qp", backend="osqp", **options)


@pytest.mark.parametrize("backend", ["clarabel", "cvxpy"])
@pytest.mark.parametrize(
    "option, value",
    [
        ("tol", "a"),
        ("tol", 1j),
        ("tol", math.nan),
        ("tol", -1.0),
        ("max_iter", -3),
        ("max_iter", 2.5),
        ("time_limit", -1.0),
        ("time_limit", math.nan),
        ("normal_force_limit", "a"),
    ],
)
def test_socp_options_are_validated(backend, option, value):
    """Before: ValueError/TypeError/OverflowError from Clarabel or cvxpy, or a NaN tolerance used."""
    with pytest.raises(gp.GraspError, match=option):
        gp.solve(ring_problem(3), "socp", backend=backend, **{option: value})


def test_qp_solver_and_backend_together_are_refused():
    """Before (the lead's note): solve_qp(problem, solver="osqp", backend="daqp") let solver win."""
    from graspopt.solvers.qp import solve_qp

    with pytest.warns(gp.GraspoptDeprecationWarning), pytest.raises(gp.GraspError, match="backend= only"):
        solve_qp(ring_problem(3), backend="daqp", solver="osqp")
    with pytest.warns(gp.GraspoptDeprecationWarning):
        assert solve_qp(ring_problem(3), solver="osqp").extras["backend"] == "osqp"


@pytest.mark.parametrize("options", [{"regularisation": "a"}, {"outer": "yes"}, {"facets": 8.0 + 1j}])
def test_qp_options_are_validated(options):
    with pytest.raises(gp.GraspError, match=next(iter(options))):
        gp.solve(ring_problem(3), "qp", **options)


def test_incircle_safety_of_the_wrong_type():
    with pytest.raises(gp.GraspError, match="safety"):
        gp.solve(ring_problem(3, torques=True), "incircle", safety="a")


@pytest.mark.parametrize(
    "make",
    [
        lambda: gp.Contacts([[0, 0, 1j]], [[0, 0, 1]]),
        lambda: gp.Contacts("abc", [[0, 0, 1]]),
        lambda: gp.Contacts(None, None),
        lambda: gp.Contacts([[0, 0, 0]], [[0, 0, 1]], mu="x"),
        lambda: gp.Contacts([[0, 0, 0]], [[0, 0, 1]], mu=[0.5, 0.5]),
        lambda: gp.GraspProblem(ring_problem(3).contacts, np.r_[1j, np.zeros(5)]),
        lambda: gp.GraspProblem(ring_problem(3).contacts, np.zeros(5)),
        lambda: gp.GraspProblem(ring_problem(3).contacts, None),
        lambda: gp.grasp_matrix([[0, 0, 0]], origin=[0, 0, 1j]),
        lambda: gp.manipulating_forces([[0, 0, 0]], "wrench"),
        lambda: gp.torque_interval([1j], [1.0], [1.0]),
        lambda: gp.friction_interval([[0, 0, 0]], [[1, 0, 0]], [[1, 0, 0]], 1j),
        lambda: metrics.torque_margin([1j], [1.0]),
        lambda: metrics.ferrari_canny(ring_problem(3).contacts, facets=8.5),
        lambda: metrics.ferrari_canny(ring_problem(3).contacts, torque_scale="x"),
        lambda: metrics.weight_multiple(ring_problem(3).contacts, "heavy", np.zeros(3)),
        lambda: metrics.weight_multiple(ring_problem(3).contacts, 0.1, np.zeros(3), gravity="g"),
        lambda: metrics.largest_disturbance(ring_problem(3).contacts, np.ones(6), max_normal="x"),
    ],
)
def test_argument_types_raise_the_packages_error(make):
    """Strings, None, wrong lengths and complex numbers (once silently truncated) are GraspErrors."""
    with pytest.raises(gp.GraspError):
        make()


# ------------------------------------------------------------------ raw exceptions: objects


def test_object_urdf_mesh_path_stays_in_its_folder(tmp_path):
    """Before: a URDF's mesh filename could point anywhere (/etc/shadow was opened)."""
    outside = tmp_path / "secret.obj"
    outside.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    folder = tmp_path / "object"
    folder.mkdir()
    for filename in ("../secret.obj", str(outside), "/etc/shadow"):
        urdf = folder / "object.urdf"
        urdf.write_text(
            f'<robot name="o"><link name="l"><visual><geometry><mesh filename="{filename}"/>'
            "</geometry></visual></link></robot>"
        )
        with pytest.raises(gp.GraspError, match="outside"):
            gp.load_object(str(urdf))


# ------------------------------------------------------------------ raw exceptions: the hand


def paper_specs(tip_radius=0.009):
    fingers = [
        gp.FingerSpec(
            f"finger{i}",
            (f"finger{i}_twist", f"finger{i}_bend1", f"finger{i}_bend2"),
            f"finger{i}_tip",
            tip_radius,
        )
        for i in (1, 2, 3)
    ]
    return fingers


def paper_urdf():
    from pathlib import Path

    return Path(gp.__file__).resolve().parent.parent / "models" / "urdf" / "paper_hand.urdf"


def test_problem_rejects_q_outside_the_joint_limits(paper_fingertip_grasp):
    """Before: a configuration the joints cannot take gave a GraspProblem (and a "feasible" grasp)."""
    hand, q, contacts, wrench = paper_fingertip_grasp
    bad = q.copy()
    k = int(hand.finger_dofs("finger1")[1])
    bad[k] = hand.upper[k] + 0.5
    with pytest.raises(gp.GraspError, match=r"q\[\d+\] \(finger1_bend1\).*outside its joint limits"):
        gp.GraspProblem(contacts, wrench, hand=hand, q=bad)
    at_limit = q.copy()
    at_limit[k] = hand.upper[k]
    assert gp.GraspProblem(contacts, wrench, hand=hand, q=at_limit).q[k] == hand.upper[k]


def test_urdf_with_lower_above_upper_is_rejected(tmp_path):
    """Before: a URDF whose lower limit exceeds its upper one loaded, and IK clipped into nothing."""
    text = (
        paper_urdf()
        .read_text()
        .replace('<limit lower="-0.6" upper="1.7"', '<limit lower="1.7" upper="-0.6"', 1)
    )
    assert '<limit lower="1.7" upper="-0.6"' in text
    path = tmp_path / "crossed.urdf"
    path.write_text(text)
    with pytest.raises(gp.GraspError, match="lower position limit"):
        gp.Hand.from_urdf(path, paper_specs())


@pytest.mark.parametrize("radius", [math.inf, math.nan, -0.001, "9 mm"])
def test_tip_radius_must_be_finite_and_non_negative(radius):
    """Before: tip_radius=inf was accepted."""
    with pytest.raises(gp.GraspError, match="tip_radius"):
        gp.Hand.from_urdf(paper_urdf(), paper_specs(radius))


def test_a_failed_hand_query_leaves_no_unchecked_kinematics(paper_fingertip_grasp):
    """Found by tests/test_fuzz.py: joint_torques(q=inf, points=None) cached the kinematics of the
    unchecked q before rejecting the points, and fingertip_positions(q=inf) then returned NaN."""
    hand = paper_fingertip_grasp[0]
    q = np.full(hand.nq, np.inf)
    with pytest.raises(gp.GraspError, match="points"):
        hand.joint_torques(q, None, None)
    with pytest.raises(gp.GraspError, match="not finite"):
        hand.fingertip_positions(q)


@pytest.mark.parametrize(
    "options, field",
    [
        ({"tol": "a"}, "tol"),
        ({"tol": -1.0}, "tol"),
        ({"max_iter": 2.5}, "max_iter"),
        ({"max_iter": 10**9}, "max_iter"),
    ],
)
def test_ik_options_are_validated(paper_fingertip_grasp, options, field):
    """Before: tol='a' raised TypeError from inside; tol=-1 and max_iter=2.5 or 1e9 were accepted."""
    hand, q, _, _ = paper_fingertip_grasp
    tips = hand.fingertip_positions(q)
    with pytest.raises(gp.GraspError, match=field):
        gp.solve_ik(hand, tips, -tips, **options)


def test_complex_points_are_rejected_not_truncated(paper_fingertip_grasp):
    hand, q, _, _ = paper_fingertip_grasp
    tips = hand.fingertip_positions(q)
    with pytest.raises(gp.GraspError, match="complex"):
        gp.solve_ik(hand, tips + 1e-3j, -tips)
    with pytest.raises(gp.GraspError, match="complex"):
        hand.check_q(q + 0j)


def test_cli_candidates_budget_is_a_one_line_error(capsys):
    """Before: --candidates 1000000000 grew past 11 GB; now the plan's budget names the field."""
    from graspopt import cli

    status = cli.main(["plan", "--object", "box", "--no-vision", "--candidates", "1000000000"])
    assert status == 2
    error = capsys.readouterr().err
    assert "n_candidates must be at most 1000000" in error


def test_a_load_outside_the_span_is_infeasible_at_any_scale():
    """Two contacts cannot balance a moment about their own line, whether the load is 1 uN or 1 N
    (found by the fuzz module: the gap test was absolute below 1 N)."""
    contacts = gp.Contacts(
        np.array([[0.001, 0, 0], [0, 0.001, 0]]), np.array([[-1.0, 0, 0], [0, -1.0, 0]]), mu=10.0
    )
    for scale in (1e-6, 1.0):
        wrench = scale * np.array([1.25, 1.25, 1.25, 1.25e-3, 1.25e-3, 1.25e-3])
        problem = gp.GraspProblem(contacts, wrench)
        assert problem.equilibrium_gap > 1e-4 * np.linalg.norm(wrench)
        for method in ("socp", "qp"):
            solution = gp.solve(problem, method)
            assert not solution.feasible and solution.status == "no equilibrium", (scale, method)


def test_a_solver_failure_on_one_candidate_is_that_candidates_rejection(monkeypatch):
    """plan() goes on past a candidate whose force problem the backend fails on numerically."""
    import graspopt.solvers as solvers

    real, calls = solvers.solve, {"n": 0}

    def first_call_fails(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 1:
            raise gp.SolverError("diverged", backend="clarabel", status="NumericalError")
        return real(*args, **kwargs)

    monkeypatch.setattr(solvers, "solve", first_call_fails)
    result = gp.plan(gp.load_hand("paper"), "box", use_vision=False, max_grasps=1, n_candidates=1500)
    assert calls["n"] >= 2 and len(result) == 1
    assert any(r.code == "no_forces" and "solver failure" in r.detail for r in result.rejected)


@pytest.mark.parametrize("target", ["abc", None, [1.0, 2.0], [0.0, 0.0, float("nan")]])
def test_aim_sensors_rejects_a_bad_target(target):
    with pytest.raises(gp.GraspError, match="target"):
        gp.aim_sensors(gp.load_hand("paper"), target, gp.load_object("box"))


# ------------------------------------------------------------------ raw exceptions found by the audit


@pytest.mark.parametrize(
    "make, field",
    [
        (lambda p, h: gp.solve(p, ["socp"]), "method"),
        (lambda p, h: gp.solve(p, "socp", objective=np.zeros(3)), "objective"),
        (lambda p, h: gp.solve(p, "qp", backend=[]), "QP solver"),
        (lambda p, h: gp.incircle_grasp(p.contacts, rule=np.zeros(2)), "rule"),
        (lambda p, h: gp.Interval(0.0, 1.0).choose(np.zeros(2)), "policy"),
        (lambda p, h: gp.load_hand(["paper"]), "hand"),
        (lambda p, h: h.finger_dofs(["finger1"]), "finger"),
        (lambda p, h: h.check_q(h.neutral(), within_limits=np.ones(2)), "within_limits"),
        (lambda p, h: gp.GraspProblem(p.contacts, p.wrench, hand="paper", q=np.zeros(13)), "hand"),
        (lambda p, h: gp.solve_ik("paper", p.contacts.points, p.contacts.normals), "hand"),
        (lambda p, h: metrics.weight_multiple(p.contacts, 0.1, np.zeros(3), hand=1.0, q=h.neutral()), "hand"),
        (lambda p, h: gp.friction_margin(np.ones((3, 3)), p.contacts.normals, []), "mu"),
        (lambda p, h: p.contacts.friction_margin("abc"), "forces"),
        (
            lambda p, h: gp.incircle_grasp_batch(p.contacts.points[None], p.contacts.normals[None], mu=1j),
            "mu",
        ),
        (lambda p, h: gp.Interval(math.nan, 1.0), "NaN"),
        (lambda p, h: gp.hand_interval(None, h.neutral(), *[p.contacts.points] * 4, 0.6), "hand"),
        (lambda p, h: gp.Hand.from_urdf(None, []), "path"),
        (lambda p, h: gp.Hand.from_urdf(paper_urdf(), "finger1"), "FingerSpec"),
        (lambda p, h: gp.Camera(fx="500"), "Camera.fx"),
        (lambda p, h: gp.SensorErrors(albedo=None), "albedo"),
        (
            lambda p, h: gp.estimate_pose(gp.load_object("box"), np.ones((8, 3)), max_iterations=1e300),
            "max_iterations",
        ),
    ],
)
def test_wrong_types_at_entry_points_are_graspErrors(paper_hand, make, field):
    """Found by the audit's probe (one malformed argument at a time): each raised TypeError,
    ValueError or AttributeError from numpy, a dict lookup or a missing attribute, or gave a NaN."""
    with pytest.raises(gp.GraspError, match=field):
        make(ring_problem(3), paper_hand)


def test_metrics_with_a_hand_check_q_within_its_limits(paper_fingertip_grasp):
    """Before: weight_multiple(hand=, q=) at a pose 0.5 rad past a joint limit gave multiples."""
    hand, q, contacts, _ = paper_fingertip_grasp
    bad = q.copy()
    k = int(hand.finger_dofs("finger1")[1])
    bad[k] = hand.upper[k] + 0.5
    with pytest.raises(gp.GraspError, match="outside its joint limits"):
        metrics.weight_multiple(contacts, 0.05, contacts.points.mean(axis=0), hand=hand, q=bad)


@pytest.mark.parametrize(
    "name, kwargs, match",
    [
        ("sphere", {"subdivisions": 20}, "subdivisions must be at most 7"),
        ("cylinder", {"sections": 10**9}, "sections must be at most 4096"),
        ("sphere", {"radius": "a"}, "radius"),
        ("capsule", {"count": 5}, "count"),
        ("duck", {"scale": [1.0, 2.0]}, "scale"),
    ],
)
def test_object_primitives_are_budgeted_and_typed(name, kwargs, match):
    """Before: subdivisions=20 built a 20-billion-face sphere; radius='a' raised ValueError."""
    with pytest.raises(gp.GraspError, match=match):
        gp.load_object(name, **kwargs)


def test_object_urdf_scale_is_checked(tmp_path):
    (tmp_path / "m.obj").write_text(
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n"
    )
    for scale in ("1 2", "0 1 1", "-1", "nan"):
        (tmp_path / "o.urdf").write_text(
            f'<robot name="o"><link name="l"><visual><geometry><mesh filename="m.obj" scale="{scale}"/>'
            "</geometry></visual></link></robot>"
        )
        with pytest.raises(gp.GraspError, match="mesh scale"):
            gp.load_object(str(tmp_path / "o.urdf"))


@pytest.fixture(scope="module")
def sphere_grasp(paper_hand):
    from test_fuzz import sphere_grasp

    sphere = gp.load_object("sphere")
    return sphere, sphere_grasp(paper_hand, sphere)


@pytest.mark.parametrize(
    "change, field",
    [
        ({"hand": "paper"}, "hand"),
        ({"mesh": None}, "mesh"),
        ({"mass": "1"}, "mass"),
        ({"gravity": [0, 0]}, "gravity"),
        ({"grasp": None}, "grasp must be a graspopt.Grasp"),
    ],
)
def test_measure_posture_rejects_bad_arguments(paper_hand, sphere_grasp, change, field):
    """Before: AttributeError/ValueError from trimesh or numpy after the scan had started."""
    sphere, grasp = sphere_grasp
    args = {
        "hand": paper_hand,
        "mesh": sphere,
        "grasp": grasp,
        "mass": 0.1,
        "gravity": (0, 0, -9.81),
        **change,
    }
    with pytest.raises(gp.GraspError, match=field):
        gp.measure_posture(args.pop("hand"), args.pop("mesh"), args.pop("grasp"), **args)


def test_plan_files_reject_bad_arguments(tmp_path):
    """Before: TypeError from pathlib, AttributeError from a non-PlanResult."""
    result = gp.plan(gp.load_hand("paper"), "box", use_vision=False, max_grasps=1)
    for bad in (
        lambda: gp.save_plan(result, None),
        lambda: gp.save_plan("result", tmp_path / "p.json"),
        lambda: gp.save_plan(result, tmp_path / "p.json", notes="one"),
        lambda: gp.save_plan(result, tmp_path / "p.json", elapsed="1 s"),
        lambda: gp.save_plan(result, tmp_path / "p.json", inputs=[1]),
        lambda: gp.load_plan(3),
    ):
        with pytest.raises(gp.GraspError):
            bad()
    assert (
        gp.load_plan(gp.save_plan(result, tmp_path / "p.json")).result[0].q.tobytes() == result[0].q.tobytes()
    )


def test_simulations_reject_bad_arguments_before_building(paper_hand, sphere_grasp):
    """Before: simulate_hold(mesh=None) raised AttributeError, an empty mesh ValueError('No points
    given'), hand='paper' AttributeError, direction='abc' ValueError."""
    pytest.importorskip("mujoco")
    import trimesh

    sphere, grasp = sphere_grasp
    for make, field in (
        (lambda: gp.simulate_hold(paper_hand, None, grasp), "mesh"),
        (lambda: gp.simulate_hold(paper_hand, trimesh.Trimesh(), grasp), "empty"),
        (lambda: gp.simulate_hold("paper", sphere, grasp), "hand"),
        (lambda: gp.simulate_hold(paper_hand, sphere, grasp, record=np.ones(3)), "record"),
        (lambda: gp.simulate_disturbance(paper_hand, sphere, grasp, "abc"), "direction"),
        (lambda: gp.simulate_manipulation(paper_hand, sphere, grasp, acceleration=1j), "acceleration"),
    ):
        with pytest.raises(gp.GraspError, match=field):
            make()
