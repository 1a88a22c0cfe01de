r"""Friction-pyramid QP: the Coulomb cones linearised, solved by any qpsolvers backend.

Each cone :math:`\|f_t\| \le \mu f_n` is replaced by a pyramid of ``k`` facets (``facets=k``)
with outward directions :math:`u_j = \cos\theta_j t_1 + \sin\theta_j t_2`,
:math:`\theta_j = 2\pi j / k`:

.. math:: u_j^\top f_i \le \rho\, \mu_i\, a_i^\top f_i, \qquad j = 1..k,

with :math:`\rho = \cos(\pi / k)` for the inner (inscribed) pyramid, whose forces are inside the
exact cone, and :math:`\rho = 1` for the outer (circumscribed) pyramid (``outer=True``), which
contains the cone, so its optimum bounds the SOCP's from the other side. With equilibrium
``G f + w = 0`` and the joint-torque limits ``-tau_max - g <= J^T f <= tau_max - g`` as linear
constraints, the objectives are

``"min_norm"``
    :math:`\min \tfrac12 \|f\|^2`; ``objective`` reports :math:`\|f\|_2` (newtons).
``"min_max_normal"``
    :math:`\min s + \tfrac{\epsilon}{2}(\|f\|^2 + s^2)` with :math:`a_i^\top f_i \le s`; the
    small ``regularisation`` :math:`\epsilon` (default ``1e-6``) makes the LP strictly convex for
    QP backends such as daqp and quadprog; ``objective`` reports the largest normal force.

``solver=`` names any of ``qpsolvers.available_solvers`` (default ``"daqp"``); extra keyword
options go to the backend. qpsolvers does not say whether a missing solution means
infeasibility or a failure, so when a backend finds none the constraint polyhedron is checked
directly with Clarabel: infeasible gives ``feasible=False``, otherwise
:class:`graspopt.SolverError` with the backend's status.
"""

from __future__ import annotations

import functools
import math
import warnings

import numpy as np

from ..errors import GraspError, SolverError
from ..problem import ForceSolution, GraspProblem

__all__ = ["QP_OBJECTIVES", "solve_qp_pyramid"]

QP_OBJECTIVES = ("min_norm", "min_max_normal")


@functools.lru_cache(maxsize=32)
def _facet_angles(facets: int) -> tuple[np.ndarray, np.ndarray]:
    theta = 2.0 * math.pi * np.arange(facets) / facets
    return np.cos(theta)[None, :, None], np.sin(theta)[None, :, None]


def _pyramid_rows(problem: GraspProblem, facets: int, outer: bool) -> np.ndarray:
    """``(n k, 3n)`` rows ``u_j^T - rho mu a^T`` on each contact's block."""
    c = problem.contacts
    n = c.n
    cos, sin = _facet_angles(facets)
    rho = 1.0 if outer else math.cos(math.pi / facets)
    # (n, k, 3): one facet normal per contact and facet.
    rows = (cos * problem.tangents[:, None, 0] + sin * problem.tangents[:, None, 1]
            - (rho * c.mu)[:, None, None] * c.normals[:, None, :])
    out = np.zeros((n, facets, n, 3))
    diag = np.arange(n)
    out[diag, :, diag, :] = rows
    return out.reshape(n * facets, 3 * n)


def _backend_status(solution) -> str:
    extras = solution.extras if isinstance(solution.extras, dict) else {}
    if "status" in extras:
        return str(extras["status"])
    info = extras.get("info")
    for attr in ("status", "status_val", "exitflag"):
        if info is not None and hasattr(info, attr):
            return str(getattr(info, attr))
    return "found" if solution.found else "not found"


def _polyhedron_infeasible(G_in, h_in, A_eq, b_eq) -> bool:
    """Whether ``{x : G_in x <= h_in, A_eq x = b_eq}`` is empty, decided by Clarabel."""
    import clarabel
    from scipy import sparse

    nx = A_eq.shape[1]
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    A = sparse.csc_matrix(np.vstack([A_eq, G_in]))
    cones = [clarabel.ZeroConeT(A_eq.shape[0]), clarabel.NonnegativeConeT(G_in.shape[0])]
    sol = clarabel.DefaultSolver(
        sparse.csc_matrix((nx, nx)), np.zeros(nx), A, np.concatenate([b_eq, h_in]), cones, settings
    ).solve()
    return str(sol.status) in ("PrimalInfeasible", "AlmostPrimalInfeasible")


def solve_qp_pyramid(
    problem: GraspProblem,
    objective: str = "min_norm",
    solver: str = "daqp",
    facets: int = 4,
    outer: bool = False,
    regularisation: float = 1e-6,
    **solver_options,
) -> ForceSolution:
    """Contact forces in linearised friction pyramids (see the module docstring).

    Parameters
    ----------
    problem : GraspProblem
    objective : {"min_norm", "min_max_normal"}
    solver : str
        A qpsolvers backend name.
    facets : int
        Pyramid facets per contact, ``>= 3``.
    outer : bool
        Circumscribed pyramid (contains the cone) instead of the inscribed one.
    regularisation : float
        ``epsilon`` of ``"min_max_normal"``, ``> 0``.
    **solver_options
        Passed to ``qpsolvers.solve_problem``.

    Returns
    -------
    ForceSolution
        ``extras`` holds ``"solver"``, ``"facets"``, ``"outer"``, ``"objective_name"``.
    """
    import qpsolvers

    if not isinstance(problem, GraspProblem):
        raise GraspError(f"problem must be a graspopt.GraspProblem, got {type(problem).__name__}")
    if solver not in qpsolvers.available_solvers:
        raise GraspError(f"unknown QP solver {solver!r}; available: {tuple(qpsolvers.available_solvers)}")
    if objective not in QP_OBJECTIVES:
        raise GraspError(f"unknown QP objective {objective!r}; available: {QP_OBJECTIVES}")
    if int(facets) != facets or facets < 3:
        raise GraspError(f"facets must be an integer >= 3, got {facets}")
    if not (math.isfinite(regularisation) and regularisation > 0):
        raise GraspError(f"regularisation must be finite and > 0, got {regularisation}")
    facets = int(facets)
    n = problem.n
    nf = 3 * n
    has_aux = objective == "min_max_normal"
    nx = nf + has_aux

    n_pyr = n * facets
    jt, grav, lim = problem.limited
    m = lim.size
    rows = n_pyr + 2 * m + n * has_aux
    G_in = np.zeros((rows, nx))
    h_in = np.zeros(rows)
    G_in[:n_pyr, :nf] = _pyramid_rows(problem, facets, outer)
    if m:
        G_in[n_pyr : n_pyr + m, :nf] = jt
        G_in[n_pyr + m : n_pyr + 2 * m, :nf] = -jt
        h_in[n_pyr : n_pyr + m] = lim - grav
        h_in[n_pyr + m : n_pyr + 2 * m] = lim + grav
    A_eq = np.zeros((6, nx))
    A_eq[:, :nf] = problem.G
    b_eq = -problem.wrench
    q = np.zeros(nx)
    if has_aux:
        # a_i . f_i - s <= 0
        r = n_pyr + 2 * m
        G_in[np.repeat(np.arange(r, r + n), 3), np.arange(nf)] = problem.contacts.normals.ravel()
        G_in[r:, nf] = -1.0
        P = regularisation * np.eye(nx)
        q[nf] = 1.0
    else:
        P = np.eye(nx)

    if solver in qpsolvers.sparse_solvers and solver not in qpsolvers.dense_solvers:
        from scipy import sparse

        qp = qpsolvers.Problem(sparse.csc_matrix(P), q, sparse.csc_matrix(G_in), h_in,
                               sparse.csc_matrix(A_eq), b_eq)
    else:
        qp = qpsolvers.Problem(P, q, G_in, h_in, A_eq, b_eq)
    try:
        with warnings.catch_warnings():
            # The backends warn on a non-optimal exit; the status is reported instead.
            warnings.simplefilter("ignore")
            sol = qpsolvers.solve_problem(qp, solver=solver, **solver_options)
    except qpsolvers.QPError as exc:
        raise SolverError(str(exc), backend=solver, status=type(exc).__name__) from None
    except TypeError as exc:
        # The backend's own function rejects an option it does not know.
        options = sorted(solver_options)
        raise GraspError(f"QP solver {solver!r} rejected the options {options}: {exc}") from None
    status = _backend_status(sol)
    extras = {"solver": solver, "facets": facets, "outer": outer, "objective_name": objective}
    if not sol.found or sol.x is None or not np.isfinite(sol.x).all():
        if _polyhedron_infeasible(G_in, h_in, A_eq, b_eq):
            return ForceSolution.infeasible(
                problem, "qp", status,
                f"no forces in the {'outer' if outer else 'inner'} {facets}-facet friction pyramids "
                "balance the load within the torque limits",
                extras,
            )
        raise SolverError("the pyramid QP has a solution the backend did not find", backend=solver,
                          status=status)
    x = np.asarray(sol.x, dtype=float)
    forces = x[:nf].reshape(n, 3)
    value = float(problem.contacts.normal_forces(forces).max()) if has_aux else float(np.linalg.norm(x[:nf]))
    return ForceSolution(
        forces=forces, torques=problem.torques(forces), intensity=None, feasible=True, objective=value,
        status=status, solve_time=0.0, method="qp", reason=None, problem=problem, extras=extras,
    )
