"""Configuration dataclasses: validation and presets."""

import dataclasses

import numpy as np
import pytest

from uav_spline_env.config import PRESETS, CostConfig, CostWeights, SplineConfig, UavLimits, preset


def test_spline_config_needs_degree_plus_one_control_points():
    assert SplineConfig(n_control=4).n_control == 4  # a single cubic segment
    assert SplineConfig(n_control=np.int64(9)).n_control == 9
    for bad in (3, 0, 5.5):
        with pytest.raises(ValueError, match="n_control must be an integer >= degree \\+ 1"):
            SplineConfig(n_control=bad)
    with pytest.raises(ValueError, match="degree"):
        SplineConfig(degree=0)
    with pytest.raises(ValueError, match=">= degree \\+ 1 = 6"):
        dataclasses.replace(SplineConfig(), degree=5, n_control=5)


def test_presets_and_overrides():
    assert preset("default") == PRESETS["default"]
    assert preset("default", n_samples=64).n_samples == 64
    assert preset("surveillance").weights.data > CostWeights().data
    assert preset("search_and_rescue").weights.length > CostWeights().length
    assert set(PRESETS) >= {"default", "surveillance", "search_and_rescue"}
    with pytest.raises(ValueError, match="unknown cost preset 'fast'"):
        preset("fast")
    with pytest.raises(dataclasses.FrozenInstanceError):
        CostConfig().n_samples = 3  # type: ignore[misc]


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: CostConfig(n_samples=1), "CostConfig.n_samples must be an integer >= 2"),
        (lambda: CostConfig(samples_per_span=-1), "CostConfig.samples_per_span"),
        (lambda: CostConfig(clearance_margin_m=0.0),
         "CostConfig.clearance_margin_m must be finite and > 0"),
        (lambda: CostConfig(airspace_scale_m=float("inf")), "CostConfig.airspace_scale_m"),
        (lambda: UavLimits(v_min_mps=float("nan")), "UavLimits.v_min_mps must be finite and > 0"),
        (lambda: UavLimits(kappa_max_per_m=-0.05), "UavLimits.kappa_max_per_m"),
        (lambda: CostWeights(obstacle=-1.0), "CostWeights.obstacle must be >= 0"),
    ],
)
def test_cost_settings_that_would_divide_by_zero_are_refused(make, message):
    with pytest.raises(ValueError, match=message):
        make()
    assert CostWeights(knots=0.0).knots == 0.0  # a term can be switched off
    assert UavLimits(kappa_max_per_m=float("inf")).kappa_max_per_m == float("inf")  # no limit
