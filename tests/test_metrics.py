"""Tests of afsmc_blocks.metrics (docs/theory.md §11) against closed-form responses."""

from __future__ import annotations

import math

import numpy as np
import pytest

from afsmc_blocks.metrics import (
    StepMetrics,
    SyncMetrics,
    crossing_time,
    reduced_percentage,
    step_metrics,
    sync_metrics,
)

T_END = 12.0
DT = 1e-3
T = np.linspace(0.0, T_END, int(round(T_END / DT)) + 1)


# --------------------------------------------------------------------------- first-order response

@pytest.fixture(scope="module")
def first_order() -> StepMetrics:
    return step_metrics(T, 1.0 - np.exp(-T), 1.0)


class TestFirstOrder:
    """y = 1 - exp(-t): t_p = -ln(1 - p), settling (2 %) = ln 50, IAE = 1 - exp(-T)."""

    @pytest.fixture
    def m(self, first_order) -> StepMetrics:
        return first_order

    def test_t10(self, m):
        assert m.t10 == pytest.approx(math.log(10 / 9), abs=1e-6)

    def test_t90(self, m):
        assert m.t90 == pytest.approx(math.log(10), abs=1e-6)

    def test_rise_time(self, m):
        assert m.rise_time == pytest.approx(math.log(9), abs=1e-6)
        assert m.rise_time == pytest.approx(m.t90 - m.t10, abs=1e-15)

    def test_no_overshoot_or_undershoot(self, m):
        assert m.overshoot_pct == 0.0
        assert m.undershoot_pct == 0.0

    def test_peak_is_the_final_value(self, m):
        assert m.peak == pytest.approx(1.0 - math.exp(-T_END), abs=1e-12)

    def test_settling_time(self, m):
        # first grid sample at or after ln 50 (|y~ - 1| = e^-t <= 0.02)
        ts = math.log(50)
        assert ts - 1e-12 <= m.settling_time <= ts + DT + 1e-12

    def test_settling_time_other_band(self):
        m = step_metrics(T, 1.0 - np.exp(-T), 1.0, band=0.05)
        assert math.log(20) - 1e-12 <= m.settling_time <= math.log(20) + DT + 1e-12

    def test_iae(self, m):
        # trapezoid error <= T * dt^2 / 12 * max|y''| = 1e-6
        assert m.iae == pytest.approx(1.0 - math.exp(-T_END), abs=2e-6)

    def test_as_dict(self, m):
        d = m.as_dict()
        assert set(d) == {"rise_time", "t10", "t90", "overshoot_pct", "undershoot_pct", "peak",
                          "settling_time", "iae"}
        assert d["t90"] == m.t90


def test_first_order_with_time_constant_and_gain():
    # y = K (1 - exp(-t/tau)) with y_ref = K: times scale by tau, IAE = K tau (1 - exp(-T/tau))
    K, tau = 3.0, 0.5
    t = np.linspace(0.0, 6.0, 60001)
    m = step_metrics(t, K * (1.0 - np.exp(-t / tau)), K)
    assert m.t10 == pytest.approx(tau * math.log(10 / 9), abs=1e-6)
    assert m.t90 == pytest.approx(tau * math.log(10), abs=1e-6)
    assert m.rise_time == pytest.approx(tau * math.log(9), abs=1e-6)
    assert m.iae == pytest.approx(K * tau * (1 - math.exp(-6.0 / tau)), abs=1e-6)


# --------------------------------------------------------------------------- second-order response

@pytest.mark.parametrize("zeta", [0.2, 0.5, 0.7])
def test_second_order_underdamped_overshoot(zeta):
    wn = 2.0
    wd = wn * math.sqrt(1 - zeta**2)
    phi = math.acos(zeta)
    t = np.linspace(0.0, 15.0, 15001)
    y = 1.0 - np.exp(-zeta * wn * t) / math.sqrt(1 - zeta**2) * np.sin(wd * t + phi)
    m = step_metrics(t, y, 1.0)
    mp = math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))
    assert m.overshoot_pct == pytest.approx(100 * mp, abs=1e-3)
    assert m.peak == pytest.approx(1 + mp, abs=1e-5)
    assert m.undershoot_pct == 0.0


def test_second_order_scaled_and_offset():
    # same shape from y0 = 2 to y_ref = 5: the normalised overshoot is unchanged; peak is y, not y~
    zeta, wn = 0.4, 1.5
    wd = wn * math.sqrt(1 - zeta**2)
    t = np.linspace(0.0, 20.0, 20001)
    base = 1.0 - np.exp(-zeta * wn * t) / math.sqrt(1 - zeta**2) * np.sin(wd * t + math.acos(zeta))
    m = step_metrics(t, 2.0 + 3.0 * base, 5.0)
    mp = math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))
    assert m.overshoot_pct == pytest.approx(100 * mp, abs=1e-3)
    assert m.peak == pytest.approx(2.0 + 3.0 * (1 + mp), abs=1e-4)


# --------------------------------------------------------------------------- undershoot

def test_initial_undershoot():
    """y = 1 - 4 e^-t + 3 e^-2t: y(0)=0, y'(0) = -2, min at t* = ln 1.5 with y(t*) = 1 - 16/12 = -1/3."""
    t = T
    y = 1.0 - 4.0 * np.exp(-t) + 3.0 * np.exp(-2 * t)
    m = step_metrics(t, y, 1.0)
    assert m.undershoot_pct == pytest.approx(100.0 / 3.0, abs=1e-4)
    # independent computation of the definition on the samples
    yn = (y - y[0]) / (1.0 - y[0])
    assert m.undershoot_pct == pytest.approx(100 * max(0.0, -yn.min()), rel=1e-12)
    # y' = e^-t (4 - 6 e^-t) > 0 after t*, so y < 1 always: no overshoot
    assert m.overshoot_pct == 0.0
    # t10: 3x^2 - 4x + 0.9 = 0 with x = e^-t < 2/3
    x10 = (4 - math.sqrt(16 - 10.8)) / 6
    assert m.t10 == pytest.approx(-math.log(x10), abs=1e-6)
    x90 = (4 - math.sqrt(16 - 1.2)) / 6
    assert m.t90 == pytest.approx(-math.log(x90), abs=1e-6)


# --------------------------------------------------------------------------- normalisation

def test_decreasing_response_equals_mirrored_increasing_one():
    # y_dec from 5 down to y_ref = 2, and its mirror around y(0) = 5 rising to 8
    u = 1.0 - np.exp(-T) - 0.3 * T * np.exp(-T)
    y_dec, y_inc = 5.0 - 3.0 * u, 5.0 + 3.0 * u
    m_dec, m_inc = step_metrics(T, y_dec, 2.0), step_metrics(T, y_inc, 8.0)
    for name in ("t10", "t90", "rise_time", "settling_time"):
        assert getattr(m_dec, name) == pytest.approx(getattr(m_inc, name), abs=1e-12), name
    assert m_dec.overshoot_pct == pytest.approx(m_inc.overshoot_pct, abs=1e-12)
    assert m_dec.undershoot_pct == pytest.approx(m_inc.undershoot_pct, abs=1e-12)
    assert m_dec.iae == pytest.approx(m_inc.iae, rel=1e-12)
    # peak is y at argmax y~: the lowest y of the decreasing response, the mirror of the other peak
    assert m_dec.peak == pytest.approx(10.0 - m_inc.peak, abs=1e-12)
    assert m_dec.peak == pytest.approx(y_dec.min(), abs=1e-12)


def test_decreasing_first_order_closed_forms():
    # y = 5 - 3 (1 - e^-t), y_ref = 2: same times as 1 - e^-t, IAE scaled by 3
    m = step_metrics(T, 5.0 - 3.0 * (1.0 - np.exp(-T)), 2.0)
    assert m.t10 == pytest.approx(math.log(10 / 9), abs=1e-6)
    assert m.t90 == pytest.approx(math.log(10), abs=1e-6)
    assert m.overshoot_pct == 0.0
    assert m.undershoot_pct == 0.0
    assert m.iae == pytest.approx(3 * (1 - math.exp(-T_END)), abs=6e-6)
    assert math.log(50) - 1e-12 <= m.settling_time <= math.log(50) + DT + 1e-12


def test_nonzero_start_increasing():
    # y from -1 to y_ref = 1: y~ = 1 - e^-t
    m = step_metrics(T, -1.0 + 2.0 * (1 - np.exp(-T)), 1.0)
    assert m.t90 == pytest.approx(math.log(10), abs=1e-6)
    assert m.iae == pytest.approx(2 * (1 - math.exp(-T_END)), abs=4e-6)


# --------------------------------------------------------------------------- levels never reached

def test_response_that_never_reaches_90_percent():
    y = 0.5 * (1.0 - np.exp(-T))
    m = step_metrics(T, y, 1.0)
    assert m.t10 == pytest.approx(-math.log(0.8), abs=1e-6)       # y~ = 0.1 at e^-t = 0.8
    assert m.t90 is None
    assert m.rise_time is None
    assert m.settling_time is None
    assert m.overshoot_pct == 0.0
    # IAE = int (0.5 + 0.5 e^-t) dt
    assert m.iae == pytest.approx(0.5 * T_END + 0.5 * (1 - math.exp(-T_END)), abs=2e-6)


def test_response_that_never_moves_toward_the_reference():
    y = -0.2 * (1.0 - np.exp(-T))
    m = step_metrics(T, y, 1.0)
    assert m.t10 is None and m.t90 is None and m.rise_time is None and m.settling_time is None
    assert m.undershoot_pct == pytest.approx(20 * (1 - math.exp(-T_END)), abs=1e-9)


def test_already_settled_from_the_first_sample():
    # |y~ - 1| <= band everywhere except the first sample: the line from 0 to 1 over [t0, t1] enters the 2 % band
    # at 98 % of the step
    t = np.linspace(0.0, 1.0, 11)
    y = np.ones_like(t)
    y[0] = 0.0
    m = step_metrics(t, y, 1.0)
    assert m.settling_time == pytest.approx(0.98 * t[1], rel=1e-12)


# --------------------------------------------------------------------------- with the derivative (Hermite)

COARSE = np.linspace(0.0, T_END, int(round(T_END / 0.05)) + 1)


def test_the_hermite_metrics_are_of_fourth_order_where_the_linear_ones_are_of_second():
    """y = 1 - exp(-t) on 0.05 s and 0.025 s grids: the crossings and settling from the Hermite cubic (with
    y' = exp(-t)) are within its interpolation bound h^4 max|y^(4)| / 384 divided by the slope |y'| there (for
    this y the two are equal: h^4 / 384); its IAE falls 16-fold when h halves; the line through the samples is
    O(h^2) off (4-fold)."""
    exact = {"t10": math.log(10 / 9), "t90": math.log(10), "settling_time": math.log(50),
             "iae": 1 - math.exp(-T_END)}
    errors = {}
    for h, t in ((0.05, COARSE), (0.025, np.linspace(0.0, T_END, int(round(T_END / 0.025)) + 1))):
        cubic = step_metrics(t, 1 - np.exp(-t), 1.0, dy=np.exp(-t))
        line = step_metrics(t, 1 - np.exp(-t), 1.0)
        errors[h] = {key: (abs(getattr(cubic, key) - value), abs(getattr(line, key) - value))
                     for key, value in exact.items()}
    for key in exact:
        (cubic_coarse, line_coarse), (cubic_fine, line_fine) = errors[0.05][key], errors[0.025][key]
        assert cubic_coarse < line_coarse / 100, (key, errors[0.05][key])
        if key == "iae":
            assert 14 < cubic_coarse / cubic_fine < 18, (key, cubic_coarse / cubic_fine)  # halve h: / 16
            assert 3.5 < line_coarse / line_fine < 4.5, (key, line_coarse / line_fine)  # halve h: / 4
        else:
            for h, error in ((0.05, cubic_coarse), (0.025, cubic_fine)):
                assert error <= h**4 / 384, (key, h, error)


def test_the_hermite_peak_lies_between_the_samples():
    """y = sin(t) sampled so that no sample is at pi/2: the peak of the cubic is 1 to O(h^4), the samples' is not."""
    t = np.linspace(0.0, 3.0, 31) + 0.037
    t[0] = 0.0
    m = step_metrics(t, np.sin(t), 0.5, dy=np.cos(t))
    assert m.peak == pytest.approx(1.0, abs=1e-6)
    assert m.overshoot_pct == pytest.approx(100.0, abs=1e-4)
    assert step_metrics(t, np.sin(t), 0.5).peak < 1.0 - 1e-4


def test_the_hermite_iae_splits_at_a_sign_change():
    """y - y_ref = cos(t) over [0, pi]: integral |cos| = 2, with the zero at pi/2 inside a step."""
    t = np.linspace(0.0, math.pi, 40)
    m = step_metrics(t, 1.0 + np.cos(t), 1.0, dy=-np.sin(t))
    assert m.iae == pytest.approx(2.0, abs=1e-6)


def test_the_hermite_sync_ise_integrates_the_cubic_of_e_squared():
    """Two agents, x1 differing by exp(-t): E^2 = exp(-2t), ISE = (1 - exp(-2T)) / 2 on a 0.05 s grid."""
    t = COARSE
    x1 = np.stack([np.zeros_like(t), np.exp(-t)])[:, :, None]
    x2 = np.stack([np.zeros_like(t), -np.exp(-t)])[:, :, None]
    exact = (1 - math.exp(-2 * T_END)) / 2
    assert sync_metrics(t, x1, [0.0], x2=x2).ise == pytest.approx(exact, abs=1e-7)
    assert abs(sync_metrics(t, x1, [0.0]).ise - exact) > 1e-5


# --------------------------------------------------------------------------- input validation

def test_start_at_reference_raises():
    with pytest.raises(ValueError):
        step_metrics(T, np.full_like(T, 0.7), 0.7)
    y = 1.0 - np.exp(-T)
    with pytest.raises(ValueError):
        step_metrics(T, y, 0.0)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_response_raises(bad):
    y = 1.0 - np.exp(-T)
    y[500] = bad
    with pytest.raises(ValueError):
        step_metrics(T, y, 1.0)


@pytest.mark.parametrize("t", [
    np.array([0.0, 1.0, 1.0, 2.0]),        # repeated sample
    np.array([0.0, 2.0, 1.0, 3.0]),        # going backwards
    np.array([3.0, 2.0, 1.0, 0.0]),        # decreasing
])
def test_non_increasing_time_raises(t):
    with pytest.raises(ValueError):
        step_metrics(t, np.array([0.0, 0.5, 0.9, 1.0]), 1.0)


def test_mismatched_or_short_series_raises():
    with pytest.raises(ValueError):
        step_metrics([0.0, 1.0, 2.0], [0.0, 1.0], 1.0)
    with pytest.raises(ValueError):
        step_metrics([0.0], [0.0], 1.0)


# --------------------------------------------------------------------------- crossing_time

def test_crossing_time_two_sample_ramp():
    t, y = [0.0, 2.0], [0.0, 1.0]
    assert crossing_time(t, y, 0.25) == pytest.approx(0.5)
    assert crossing_time(t, y, 0.9) == pytest.approx(1.8)
    assert crossing_time(t, y, 1.0) == pytest.approx(2.0)
    assert crossing_time(t, y, 1.5) is None


def test_crossing_time_offset_ramp():
    # from (1, 0.2) to (3, 0.6): level 0.5 at 1 + (0.3 / 0.4) * 2 = 2.5
    assert crossing_time(np.array([1.0, 3.0]), np.array([0.2, 0.6]), 0.5) == pytest.approx(2.5)


def test_crossing_time_already_above_at_start():
    assert crossing_time([4.0, 5.0], [0.8, 1.0], 0.5) == 4.0


def test_crossing_time_first_crossing_only():
    # crosses 0.5 between samples 1-2, drops, crosses again later
    t = [0.0, 1.0, 2.0, 3.0, 4.0]
    y = [0.0, 0.4, 0.8, 0.1, 0.9]
    assert crossing_time(t, y, 0.5) == pytest.approx(1.25)


# --------------------------------------------------------------------------- sync_metrics

def _stack(*agents):
    return np.stack(agents)          # (N, K, n)


def test_sync_identical_agents():
    t = np.linspace(0, 5, 501)
    traj = np.stack([1 - np.exp(-t), 2 * (1 - np.exp(-2 * t))], axis=-1)     # (K, 2)
    x1 = _stack(traj, traj, traj)
    m = sync_metrics(t, x1, [1.0, 2.0])
    assert isinstance(m, SyncMetrics)
    assert m.error.shape == t.shape
    np.testing.assert_array_equal(m.error, 0.0)
    assert m.ise == 0.0
    assert m.final_error == 0.0
    # final tracking = max(e^-5, 2 e^-10)
    assert m.final_tracking == pytest.approx(max(math.exp(-5), 2 * math.exp(-10)), rel=1e-12)
    assert m.holds


def test_sync_constant_offsets():
    t = np.linspace(0, 4, 81)
    ref = np.array([1.0, -0.5])
    leader = np.tile(ref, (len(t), 1))                        # agent 1 sits on the reference
    d2, d3 = np.array([0.03, -0.04]), np.array([0.0, 0.12])
    x1 = _stack(leader, leader + d2, leader + d3)
    m = sync_metrics(t, x1, ref)
    e = math.sqrt(0.03**2 + 0.04**2 + 0.12**2)                # = 0.13
    np.testing.assert_allclose(m.error, e, rtol=1e-12)
    assert m.final_error == pytest.approx(e, rel=1e-12)
    assert m.ise == pytest.approx(e**2 * 4.0, rel=1e-12)
    assert m.final_tracking == pytest.approx(0.12, rel=1e-12)
    assert not m.holds                                          # 0.13 > 1e-2


def test_sync_small_offset_holds_and_tolerance():
    t = np.linspace(0, 2, 21)
    ref = np.array([0.0, 1.0])
    leader = np.tile(ref, (len(t), 1))
    x1 = _stack(leader, leader + np.array([0.003, 0.004]))    # E = 0.005
    assert sync_metrics(t, x1, ref).holds
    m = sync_metrics(t, x1, ref, tol=0.004)
    assert m.final_error == pytest.approx(0.005, rel=1e-12)
    assert not m.holds


def test_sync_error_agrees_but_tracking_fails():
    # every agent identical (E = 0) but all far from the reference: sync does not hold
    t = np.linspace(0, 1, 11)
    traj = np.full((len(t), 1), 0.5)
    m = sync_metrics(t, _stack(traj, traj), [1.0])
    assert m.final_error == 0.0
    assert m.final_tracking == pytest.approx(0.5)
    assert not m.holds


def test_sync_time_varying_error_ise():
    # agent 2 = agent 1 + a e^-t on one channel: E = a e^-t, ISE = a^2 (1 - e^-2T) / 2
    t = np.linspace(0, 3, 30001)
    a = 0.4
    leader = np.zeros((len(t), 1))
    x1 = _stack(leader, leader + a * np.exp(-t)[:, None])
    m = sync_metrics(t, x1, [0.0])
    np.testing.assert_allclose(m.error, a * np.exp(-t), rtol=1e-12)
    assert m.ise == pytest.approx(a**2 * (1 - math.exp(-6)) / 2, rel=1e-7)


def test_sync_bad_inputs():
    t = np.linspace(0, 1, 5)
    with pytest.raises(ValueError):
        sync_metrics(t, np.zeros((2, 5)), [0.0])               # not 3-D
    with pytest.raises(ValueError):
        sync_metrics(t, np.zeros((2, 4, 1)), [0.0])            # K mismatch
    bad = np.zeros((2, 5, 1))
    bad[1, 2, 0] = np.nan
    with pytest.raises(ValueError):
        sync_metrics(t, bad, [0.0])
    with pytest.raises(ValueError):
        sync_metrics(t[::-1], np.zeros((2, 5, 1)), [0.0])


# --------------------------------------------------------------------------- reduced_percentage

def test_reduced_percentage():
    assert reduced_percentage(2, 1) == pytest.approx(50.0)
    assert reduced_percentage(4.0, 3.0) == pytest.approx(25.0)
    assert reduced_percentage(1.0, 1.5) == pytest.approx(-50.0)
    assert reduced_percentage(1.7455, 1.7163) == pytest.approx(100 * 0.0292 / 1.7455)


def test_reduced_percentage_zero_conventional():
    with pytest.raises(ValueError):
        reduced_percentage(0, 1)
    with pytest.raises(ValueError):
        reduced_percentage(0.0, 0.0)
