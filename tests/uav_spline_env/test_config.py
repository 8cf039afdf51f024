"""Configuration dataclasses: validation and presets."""

import dataclasses

import numpy as np
import pytest

from uav_spline_env.config import PRESETS, SplineConfig, preset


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
    with pytest.raises(ValueError, match="unknown cost preset 'fast'"):
        preset("fast")
