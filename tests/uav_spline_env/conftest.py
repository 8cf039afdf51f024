import pytest

from uav_spline_env.problem import Problem
from uav_spline_env.scenarios import paper_like, wall_gap


@pytest.fixture(scope="session")
def paper_problem() -> Problem:
    return Problem.from_scenario(paper_like(2))


@pytest.fixture(scope="session")
def wall_problem() -> Problem:
    return Problem.from_scenario(wall_gap())
