"""Calibration of the predicted std, without a collection: coverage and CRPS on known Gaussians, the
recalibration map's search (it finds a known over-confidence and a std too narrow where errors are
large, serves both ± 1 and ± 2 std on heavy-tailed errors, and leaves a calibrated std alone), and its round trip through a run record."""

import math

import numpy as np
import pytest

from affcli.evaluation.calibration import (ONE_SIGMA, TWO_SIGMA, Residuals, channel_stats, fit_map, gaussian_crps,
                                           meets_target, observed_coverage)
from affcli.model.std_map import IDENTITY, StdMap


def _residuals(true_std: np.ndarray, claimed_std: np.ndarray, seed: int = 0) -> Residuals:
    """Errors drawn with `true_std`, reported with `claimed_std` (both (R, M); normalised = physical)."""
    err = np.random.default_rng(seed).normal(size=true_std.shape) * true_std
    return Residuals(err, claimed_std.copy(), claimed_std.copy())


def test_a_calibrated_gaussian_covers_68_and_95_percent_and_keeps_the_identity():
    std = np.random.default_rng(1).uniform(0.5, 2.0, size=(400, 50))
    r = _residuals(std, std)
    st = channel_stats(r)
    assert st["coverage_1sd"] == pytest.approx(ONE_SIGMA, abs=0.01)
    assert st["coverage_2sd"] == pytest.approx(TWO_SIGMA, abs=0.01)
    lo, hi = st["coverage_2sd_ci"]
    assert lo < st["coverage_2sd"] < hi and hi - lo < 0.02
    assert st["mace"] < 0.01 and meets_target(st)
    m = fit_map(r)
    assert m.power == 1.0 and m.factor == pytest.approx(1.0, abs=0.05)


def test_the_map_undoes_an_over_confident_std():
    std = np.random.default_rng(2).uniform(0.5, 2.0, size=(400, 50))
    r = _residuals(3.0 * std, std)  # the model claims a third of its real spread
    assert channel_stats(r)["coverage_2sd"] < 0.6
    m = fit_map(r)
    assert m.power == 1.0 and m.factor == pytest.approx(3.0, rel=0.05)
    st = channel_stats(r, m)
    assert meets_target(st) and st["mace"] < 0.01
    assert st["sharpness"] == pytest.approx(3.0 * channel_stats(r)["sharpness"], rel=0.05)


def test_the_power_fixes_a_std_too_narrow_where_the_errors_are_large():
    # the real spread grows as the claimed std squared: no single factor covers both ends
    std = np.random.default_rng(3).uniform(0.2, 2.0, size=(600, 40))
    r = _residuals(std**2, std)
    best_factor_only = min((channel_stats(r, StdMap(f, 1.0, 1.0))["mace"], f) for f in np.linspace(0.5, 3, 26))
    m = fit_map(r)
    assert m.power == pytest.approx(2.0, abs=0.15)
    st = channel_stats(r, m)
    assert st["mace"] < 0.015 < best_factor_only[0]
    assert meets_target(st)


def test_on_heavy_tails_the_factor_serves_both_intervals_a_user_reads():
    # Laplace errors: no Gaussian std covers 68 % and 95 % exactly. The factor that minimises MACE
    # fits the body and leaves ± 2 std at 88 %; the fitted one meets both of the target's bands.
    std = np.random.default_rng(4).uniform(0.5, 2.0, size=(400, 50))
    err = np.random.default_rng(5).laplace(size=std.shape) * std / math.sqrt(2)
    r = Residuals(err, std.copy(), std.copy())
    _, mace_factor = min((channel_stats(r, StdMap(f, 1.0, 1.0))["mace"], f) for f in np.linspace(0.5, 3, 51))
    assert channel_stats(r, StdMap(mace_factor, 1.0, 1.0))["coverage_2sd"] < 0.92
    m = fit_map(r)
    st = channel_stats(r, m)
    assert m.power == 1.0 and meets_target(st)
    assert st["coverage_2sd"] > 0.92 and st["coverage_1sd"] < 0.73


def test_coverage_is_counted_per_level():
    abs_z = np.array([0.1, 0.5, 1.0, 1.5, 3.0])
    cov = observed_coverage(abs_z, np.array([ONE_SIGMA, TWO_SIGMA]))
    assert cov.tolist() == [0.6, 0.8]  # |z| <= 1: three of five; <= 2: four


def test_gaussian_crps_matches_its_closed_form_and_limits():
    # zero error, unit std: 2 phi(0) - 1/sqrt(pi)
    assert gaussian_crps(np.array([0.0]), np.array([1.0]))[0] == pytest.approx(2 / math.sqrt(2 * math.pi) - 1 / math.sqrt(math.pi))
    # a vanishing std: the absolute error
    assert gaussian_crps(np.array([0.3]), np.array([1e-6]))[0] == pytest.approx(0.3, abs=1e-5)
    # against a numerical integral of (F(x) - 1{x >= y})^2
    x = np.linspace(-12, 12, 200001)
    mu, sd, y = 0.4, 1.7, -0.9
    cdf = 0.5 * (1 + np.vectorize(math.erf)((x - mu) / (sd * math.sqrt(2))))
    numeric = np.trapezoid((cdf - (x >= y)) ** 2, x)
    assert gaussian_crps(np.array([y - mu]), np.array([sd]))[0] == pytest.approx(numeric, rel=1e-4)


def test_a_map_round_trips_through_the_run_record_and_maps_monotonically():
    from conftest import tiny_record
    from affcli.run_record import RunRecord

    m = StdMap(1.3, 1.4, 0.2)
    rec = tiny_record().copy(calibration={"effect": m.to_json()})
    back = RunRecord.from_json(rec.to_json())
    assert StdMap.from_json(back.calibration["effect"]) == m
    assert RunRecord.from_json(tiny_record().to_json()).calibration == {}  # a run without one
    s = np.array([0.05, 0.2, 0.8])
    out = m.apply(s)
    assert out[1] == pytest.approx(1.3 * 0.2) and np.all(np.diff(out) > 0)
    assert np.allclose(IDENTITY.apply(s), s)
