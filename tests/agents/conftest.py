import numpy as np
import pytest

from uav_spline_env.problem import Problem


@pytest.fixture
def cost_batches(monkeypatch):
    """Every batch of interior knots passed to ``Problem.cost_of_knots``, in call order."""
    batches = []
    original = Problem.cost_of_knots

    def record(self, interior, samples=False):
        batches.append(np.array(interior))
        return original(self, interior, samples)

    monkeypatch.setattr(Problem, "cost_of_knots", record)
    return batches
