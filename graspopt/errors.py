"""The package's exceptions.

Every error graspopt raises on bad input is a :class:`GraspError` (a ``ValueError``), so a caller
can catch one type. Infeasible grasps are not errors: they are results with ``feasible=False``
and a reason.
"""

from __future__ import annotations


class GraspError(ValueError):
    """Invalid input to graspopt: a wrong shape, a non-finite value, an unknown name."""


class SolverError(GraspError):
    """A numerical backend failed (as opposed to proving a problem infeasible).

    Attributes
    ----------
    backend : str
        The backend that failed, e.g. ``"clarabel"``.
    status : str
        The backend's own status string.
    """

    def __init__(self, message: str, *, backend: str, status: str):
        super().__init__(f"{backend}: {message} (status: {status})")
        self.backend = backend
        self.status = status
