"""The session's [gng] section: GNGParams' defaults (one source), target_error in cloud units,
and the convergence settings (defaults, checks)."""

from __future__ import annotations

import re
import tomllib

import numpy as np
import pytest

from controller.commands.model import GNG_DEFAULTS
from controller.config import EXAMPLE_TOML, GNGConfig, validate_config
from controller.errors import ConfigError
from selscan.gng import GNGParams, train_gng
from selscan.metrics import map_metrics
from selscan.normalize import fit_normalization
from selscan.synthetic import panel_with_handle

SHARED = ("eps_b", "eps_n", "lam", "a_max", "alpha", "d")


def test_session_defaults_are_the_librarys_and_selscan_models() -> None:
    session, library = GNGConfig(), GNGParams()
    for name in SHARED:
        assert getattr(session, name) == getattr(library, name), name
        assert getattr(session, name) == GNG_DEFAULTS[name], name
    assert (session.eps_b, session.eps_n) == (0.2, 0.006)


def test_the_example_shows_the_defaults() -> None:
    example = tomllib.loads(EXAMPLE_TOML)["gng"]
    defaults = GNGConfig()
    for name in SHARED:
        assert example[name] == getattr(defaults, name), name
    assert "0.0006" not in EXAMPLE_TOML
    assert "metres" in EXAMPLE_TOML.split("[gng]")[1].split("[roi]")[0]


@pytest.mark.parametrize("scale", [1.0, 10.0])
def test_target_error_is_converted_with_the_clouds_normalisation(scale: float) -> None:
    points = panel_with_handle(3000, np.random.default_rng(0)) * scale
    norm = fit_normalization(points)
    target_m = 0.004 * scale
    config = validate_config({"gng": {"target_error": target_m, "max_nodes_fraction": None}})
    params = config.gng.params(points.shape[0], norm)
    assert params.target_error == pytest.approx(float(norm.unscale_length(target_m)))
    assert params.target_error != pytest.approx(target_m)
    # Trained in normalised units, the map stops where the error in metres meets the target.
    neural_map = train_gng(norm.apply(points), params, np.random.default_rng(0))
    assert neural_map.stop_reason == "target_error"
    metrics = map_metrics(neural_map, points, norm)
    assert metrics.quantization_error <= target_m
    assert metrics.quantization_error > 0.5 * target_m  # it stopped near the target, not far past


def test_without_a_normalisation_the_target_is_passed_on_for_validation() -> None:
    assert GNGConfig(target_error=0.01).params(100).target_error == 0.01
    assert GNGConfig().params(100).target_error is None


def test_the_map_converges_by_default_and_the_example_says_so() -> None:
    defaults = GNGConfig()
    assert (defaults.adapt_epochs, defaults.adapt_plateau) == (10, 0.01)
    example = tomllib.loads(EXAMPLE_TOML)["gng"]
    assert (example["adapt_epochs"], example["adapt_plateau"]) == (10, 0.01)
    assert validate_config({"gng": {"adapt_epochs": 0}}).gng.adapt_epochs == 0


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ({"adapt_epochs": -1}, "gng.adapt_epochs: Input should be greater than or equal to 0"),
        ({"adapt_epochs": 2.5}, "gng.adapt_epochs must be an integer, not 2.5"),
        ({"adapt_epochs": True}, "gng.adapt_epochs must be an integer, not true"),
        ({"adapt_plateau": 1.0}, "gng.adapt_plateau: Input should be less than 1"),
        ({"adapt_plateau": -0.1}, "gng.adapt_plateau: Input should be greater than or equal to 0"),
        ({"adapt_plateau": "0.01"}, 'gng.adapt_plateau must be a number, not "0.01"'),
        ({"adapt_plateau": float("nan")}, "gng.adapt_plateau"),
        ({"adapt_epoch": 3}, "unknown key 'gng.adapt_epoch'"),
    ],
)
def test_bad_convergence_settings_name_the_key(value: dict[str, object], message: str) -> None:
    with pytest.raises(ConfigError, match=re.escape(message)):
        validate_config({"gng": value})
