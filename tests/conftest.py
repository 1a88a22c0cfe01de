"""Fixtures shared by the test modules."""

from __future__ import annotations

import os

import pytest
from hypothesis import settings

from benchmarks.bench_solvers import paper_fingertip_grasp as _paper_fingertip_grasp

# Property tests explore new examples on a developer's machine; in CI (``CI`` set, as .ci/run's
# caller sets it) they replay the same derandomised ones, so a run's verdict is the code's alone.
settings.register_profile("ci", derandomize=True)
if os.environ.get("CI"):
    settings.load_profile("ci")


@pytest.fixture()
def paper_fingertip_grasp():
    """``(hand, q, contacts, wrench)``: the paper hand touching a 50 g object at its fingertips,
    the benchmark's grasp problem."""
    return _paper_fingertip_grasp()
