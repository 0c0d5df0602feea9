"""Response classification and threshold search, against signals with known behaviour."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from ersa.analysis import (
    ClassifierSettings,
    ResponseClass,
    classify_response,
    envelope_peaks,
    find_threshold,
    find_thresholds_batch,
)

F = 0.18                  # frequency of the test oscillations [Hz]
OMEGA = 2 * np.pi * F     # [rad/s]
T = np.arange(0.0, 300.0, 0.01)
ALPHA0 = 0.0349           # initial rotation of the toy free vibrations [rad]


def sine(rate: float, t: np.ndarray = T, phase: float = 0.0) -> np.ndarray:
    return np.exp(rate * t) * np.sin(OMEGA * t + phase)


# --------------------------------------------------------------------------- envelope


def test_envelope_of_a_coarsely_sampled_sine_is_interpolated():
    # 22 samples per period: raw sample maxima are off by up to 1 - cos(omega dt / 2) = 1 %
    t = np.arange(0.0, 100.0, 0.25)
    x = 0.5 + np.sin(OMEGA * t + 0.3)  # offset 0.5 must not matter
    tp, amp = envelope_peaks(t, x)
    assert len(amp) == 35  # 36 interior extrema in 100 s at 0.18 Hz
    assert np.max(np.abs(amp - 1.0)) < 2e-4
    # an amplitude is dated midway between a maximum and a minimum: at a zero crossing
    # of the sine, (k + 1) pi - 0.3 = omega t
    k = np.round(OMEGA * tp / np.pi + 0.3 / np.pi) - 1
    assert np.max(np.abs(tp - ((k + 1) * np.pi - 0.3) / OMEGA)) < 2e-3
    raw = np.abs(np.diff(x[1:-1][(np.diff(np.sign(np.diff(x))) != 0)])) / 2
    assert np.max(np.abs(raw - 1.0)) > 2e-3  # what interpolation buys


def test_envelope_on_uneven_sampling_and_plateaus():
    rng = np.random.default_rng(1)
    t = np.sort(rng.uniform(0.0, 100.0, 4000))
    tp, amp = envelope_peaks(t, 2.0 * np.sin(OMEGA * t))
    assert np.max(np.abs(amp - 2.0)) < 1e-3
    # a clipped sine: its flat tops count once each, centred
    tc = np.arange(0.0, 50.0, 0.01)
    tp, amp = envelope_peaks(tc, np.clip(np.sin(OMEGA * tc), -0.8, 0.8))
    assert len(amp) == 17 and np.allclose(amp, 0.8, rtol=1e-12)


def test_envelope_of_signals_without_oscillation_is_empty():
    for x in (np.zeros(100), np.linspace(0, 1, 100), np.array([0.0, 1.0, 0.0])):
        tp, amp = envelope_peaks(np.arange(x.size, dtype=float), x)
        assert tp.size == amp.size == 0


# --------------------------------------------------------------------------- classifier


@pytest.mark.parametrize("rate, kind", [(-0.02, "decaying"), (0.01, "growing"),
                                        (-0.002, "decaying"), (0.0, "limit_cycle")])
def test_exponential_sines_give_their_rate(rate, kind):
    r = classify_response(T, ALPHA0 * sine(rate))
    assert r.kind == kind
    assert r.unstable == (kind != "decaying")
    if rate:  # an exact exponential envelope: the fit recovers it to round-off (1e-10)
        assert r.growth_rate == pytest.approx(rate, rel=1e-6)
        # the fit window is the last half of the amplitudes after 60 s of transient
        assert r.amplitude_end / r.amplitude_start == pytest.approx(
            math.exp(rate * (r.fit_window[1] - r.fit_window[0])), rel=1e-6)
    else:
        assert abs(r.growth_rate) < 1e-9
        assert r.amplitude_start == pytest.approx(ALPHA0, rel=1e-6)
    assert r.n_peaks == 43  # 108 half cycles in 300 s, 86 after 60 s, half of them
    assert 180.0 < r.fit_window[0] < 181.5 and r.fit_window[1] > 297.0


def test_very_slow_decay_over_300_s_is_decaying():
    # 0.18 Hz, exp(-0.002 t): the envelope loses only 21 % over the fit window
    r = classify_response(T, sine(-0.002))
    assert r.kind == "decaying" and not r.unstable
    assert r.growth_rate == pytest.approx(-0.002, rel=1e-6)


def test_rate_is_independent_of_offset_and_phase():
    base = classify_response(T, sine(-0.02)).growth_rate
    shifted = classify_response(T, 0.3 + sine(-0.02, phase=1.1)).growth_rate
    assert shifted == pytest.approx(base, rel=1e-6)


def test_van_der_pol_grows_then_settles_into_a_limit_cycle():
    # x'' - mu omega (1 - x^2) x' + omega^2 x = 0: from 0.01 the amplitude grows at
    # mu omega / 2 = 0.11 1/s and settles on the cycle of amplitude 2 (to O(mu^2))
    mu = 0.2

    def rhs(_t, y):
        return [y[1], mu * OMEGA * (1 - y[0] ** 2) * y[1] - OMEGA**2 * y[0]]

    sol = solve_ivp(rhs, (0.0, 300.0), [0.01, 0.0], t_eval=np.arange(0.0, 300.0, 0.02),
                    method="DOP853", rtol=1e-9, atol=1e-12)
    r = classify_response(sol.t, sol.y[0])
    assert r.kind == "limit_cycle" and r.unstable
    assert abs(r.growth_rate) < 1e-6
    assert r.amplitude_end == pytest.approx(2.0, rel=0.01)
    # the same run judged on its growth only
    early = sol.t <= 40.0
    g = classify_response(sol.t[early], sol.y[0][early])
    assert g.kind == "growing"
    # the reference: the averaged amplitude equation Ȧ = (μω/2) A (1 − A²/4), solved in
    # closed form from A(0) = 0.01, over the classifier's fit window (the linear rate
    # μω/2 alone is 3.7 % off there, as the amplitude nears 1; measured 0.13 % apart)
    t0, t1 = g.fit_window

    def averaged(t: float) -> float:
        return 2.0 / math.sqrt(1.0 + (4.0 / 0.01**2 - 1.0) * math.exp(-mu * OMEGA * t))
    rate = (math.log(averaged(t1)) - math.log(averaged(t0))) / (t1 - t0)
    assert g.growth_rate == pytest.approx(rate, rel=0.01)


def test_logistic_saturation_is_a_limit_cycle():
    a = 1.0 / (1.0 + 99.0 * np.exp(-0.1 * T))  # 0.01 -> 1, saturated after about 100 s
    r = classify_response(T, a * np.sin(OMEGA * T))
    assert r.kind == "limit_cycle"
    assert r.amplitude_end == pytest.approx(1.0, rel=1e-6)


def test_diverged_flag_wins_and_keeps_the_statistics():
    x = sine(0.05)
    r = classify_response(T, x, diverged=True)
    assert r.kind == "diverged" and r.unstable
    assert r.growth_rate == pytest.approx(0.05, rel=1e-6)
    # a run that blew up to non-finite values is cut before them
    x[-100:] = np.nan
    assert classify_response(T, x, diverged=True).kind == "diverged"
    with pytest.raises(ValueError, match="non-finite"):
        classify_response(T, x)


def test_a_decay_down_to_a_noise_floor_is_decaying():
    x = sine(-0.2) + 1e-9 * np.sin(OMEGA * T + 1.0)  # dies out onto a constant ripple
    r = classify_response(T, x)
    assert r.kind == "decaying" and "died out" in r.reason
    assert r.amplitude_end == pytest.approx(1e-9, rel=1e-3)
    r = classify_response(T, x, settings=ClassifierSettings(vanish_ratio=0.0))
    assert r.kind == "limit_cycle"  # without the rule, the ripple reads as a limit cycle


def test_zero_and_non_oscillating_signals():
    r = classify_response(T, np.zeros_like(T))
    assert r.kind == "decaying" and r.n_peaks == 0 and math.isnan(r.growth_rate)
    assert classify_response(T, np.exp(0.02 * T)).kind == "growing"       # static divergence
    assert classify_response(T, 0.1 * (1 - np.exp(-T))).kind == "decaying"  # settles


def test_few_peaks_fall_back_to_the_amplitude_ratio():
    t = np.arange(0.0, 20.0, 0.01)  # 3.6 cycles: 5 amplitudes after the transient
    r = classify_response(t, sine(0.0, t))
    assert r.n_peaks == 5 and r.kind == "limit_cycle" and "min_peaks" in r.reason
    r = classify_response(t, sine(-0.05, t))  # ratio exp(-0.05 * 11.1) = 0.57
    assert r.kind == "decaying" and r.growth_rate == pytest.approx(-0.05, rel=1e-5)
    assert classify_response(t, sine(0.05, t)).kind == "growing"


def test_classifier_rejects_bad_input():
    with pytest.raises(ValueError, match="same length"):
        classify_response(T, T[:-1])
    with pytest.raises(ValueError, match="increasing"):
        classify_response(T[::-1], T)
    with pytest.raises(ValueError, match="1-D"):
        classify_response(T.reshape(-1, 2), T.reshape(-1, 2))
    with pytest.raises(ValueError, match="empty"):
        classify_response([], [])
    for bad in ({"skip_fraction": 1.0}, {"fit_fraction": 0.0}, {"growth_tolerance": -1e-6},
                {"min_peaks": 1}, {"min_peaks": 2.5}, {"decay_ratio": 1.0},
                {"vanish_ratio": -0.1}):
        with pytest.raises(ValueError):
            ClassifierSettings(**bad)


# --------------------------------------------------------------------------- toy system


@functools.cache
def _toy(v: float, zeta0: float) -> ResponseClass:
    return _toy_batch((v,), (zeta0,))[0]


def _toy_batch(vs, zeta0s) -> list[ResponseClass]:
    """Free vibrations of x'' + 2 zeta(v) omega x' + omega^2 x = 0 from x = ALPHA0,
    zeta = zeta0 - 0.0005 v (flutter at v* = zeta0 / 0.0005), integrated together."""
    zeta = np.asarray(zeta0s) - 0.0005 * np.asarray(vs)
    n = zeta.size

    def rhs(_t, y):
        return np.concatenate([y[n:], -2 * zeta * OMEGA * y[n:] - OMEGA**2 * y[:n]])

    sol = solve_ivp(rhs, (0.0, 300.0), np.r_[np.full(n, ALPHA0), np.zeros(n)],
                    t_eval=np.arange(0.0, 300.0, 0.05), method="DOP853", rtol=1e-7,
                    atol=1e-12)
    return [classify_response(sol.t, sol.y[k]) for k in range(n)]


def test_bisection_on_a_simulated_oscillator_finds_its_flutter_speed():
    seen = []
    found = find_threshold(lambda v: _toy(v, 0.02).unstable, 30.0, 50.0, tol=0.1,
                           on_evaluate=lambda v, u: seen.append((v, u)))
    assert found.bracketed and found.hi - found.lo <= 0.1
    assert abs(found.value - 40.0) <= 0.1
    assert found.lo < 40.0 <= found.hi + 0.02  # 0.02 m/s: growth_tolerance / |d sigma / dv|
    assert found.n_evaluations == 2 + math.ceil(math.log2(20 / 0.1))
    assert tuple(seen) == found.evaluations
    assert found.evaluations[:3] == ((30.0, False), (50.0, True), (40.0, True))


def test_batched_bisection_equals_sequential_and_finds_each_speed():
    speeds = np.array([26.3, 40.0, 61.7])  # below, inside and above the bracket [30, 50]
    zeta0 = 0.0005 * speeds
    calls = []

    def many(vs):
        calls.append(vs.copy())
        active = np.isfinite(vs)
        out = np.zeros(vs.shape, dtype=bool)
        out[active] = [r.unstable for r in _toy_batch(vs[active], zeta0[active])]
        return out

    batch = find_thresholds_batch(many, 30.0, 50.0, 3, tol=0.1)
    sequential = [find_threshold(lambda v, z=z: _toy(v, z).unstable, 30.0, 50.0, tol=0.1)
                  for z in zeta0]
    assert batch == tuple(sequential)
    for found, speed in zip(batch, speeds, strict=True):
        assert found.bracketed and abs(found.value - speed) <= 0.1
    assert len(calls) == max(f.n_evaluations for f in batch)
    assert all(np.isfinite(c).any() for c in calls)


# --------------------------------------------------------------------------- threshold


def test_bisection_of_a_step_function():
    found = find_threshold(lambda v: v > 47.31, 30.0, 50.0)
    assert found.bracketed and found.lo < 47.31 <= found.hi and found.hi - found.lo <= 0.1
    assert abs(found.value - 47.31) <= 0.05 and found.value == (found.lo + found.hi) / 2
    assert found.n_evaluations == 10


@pytest.mark.parametrize("threshold, values", [
    (83.0, [30.0, 50.0, 70.0, 90.0]),  # stable at hi: the bracket moves up by 20
    (12.3, [30.0, 10.0]),              # unstable at lo: down by 20, hi is not evaluated
])
def test_bracket_expands_to_the_threshold(threshold, values):
    found = find_threshold(lambda v: v > threshold, 30.0, 50.0)
    assert [v for v, _ in found.evaluations[:len(values)]] == values
    assert found.bracketed and found.lo < threshold <= found.hi
    assert found.n_evaluations == len(values) + 8  # 20 -> 0.078 in 8 halvings


def test_unbracketed_searches_are_reported():
    found = find_threshold(lambda v: True, 30.0, 50.0, step=20.0, max_expand=3)
    assert not found.bracketed and found.value is None
    assert [v for v, _ in found.evaluations] == [30.0, 10.0, -10.0, -30.0]
    assert (found.lo, found.hi) == (-30.0, 30.0) and "unstable" in found.reason
    found = find_threshold(lambda v: False, 30.0, 50.0, step=5.0, max_expand=2)
    assert not found.bracketed and [v for v, _ in found.evaluations] == [30.0, 50.0, 55.0, 60.0]
    assert "stable" in found.reason
    found = find_threshold(lambda v: v > -5.0, 30.0, 50.0, lower_limit=0.0)
    assert not found.bracketed and [v for v, _ in found.evaluations] == [30.0, 10.0, 0.0]
    assert "lower limit" in found.reason


def test_batch_follows_the_sequential_search_problem_by_problem():
    limits = np.array([-3.0, 5.0, 12.3, 31.0, 47.31, 49.99, 83.0, 400.0])
    lo = np.array([0.0, 0.0, 10.0, 30.0, 30.0, 30.0, 30.0, 30.0])
    seen = []

    def many(vs):
        seen.append(vs.copy())
        return np.where(np.isfinite(vs), vs > limits, False)

    batch = find_thresholds_batch(many, lo, 50.0, len(limits), tol=0.05, max_expand=5,
                                  on_evaluate=lambda v, u: None, lower_limit=0.0)
    sequential = tuple(find_threshold(lambda v, x=x: v > x, lo_k, 50.0, tol=0.05,
                                      max_expand=5, lower_limit=0.0)
                       for x, lo_k in zip(limits, lo, strict=True))
    assert batch == sequential
    assert [f.bracketed for f in batch] == [False] + [True] * 6 + [False]
    assert len(seen) == max(f.n_evaluations for f in batch)
    # finished problems get NaN
    assert np.isnan(seen[-1][0]) and np.isfinite(seen[-1]).any()


@pytest.mark.parametrize(("threshold", "expected"), [
    # up: 30, 34 stable, then 38 (4), 46 (8), 62 (16), 94 (32): [62, 94] bisected
    (70.0, [30.0, 34.0, 38.0, 46.0, 62.0, 94.0]),
    # down: 30 unstable, then 26 (4), 18 (8), 2 (16), then the lower limit 1: [1, 2]
    (1.5, [30.0, 26.0, 18.0, 2.0, 1.0]),
])
def test_doubling_growth_widens_by_steps_that_double(threshold, expected):
    """growth="doubling" after one equal step: the expansion steps 4, 8, 16, 32 m/s
    (sequences worked out by hand), then the bisection of the last step's bracket to tol."""
    found = find_threshold(lambda v: v > threshold, 30.0, 34.0, tol=0.1, lower_limit=1.0,
                           growth="doubling", doubling_after=1)
    values = [v for v, _ in found.evaluations]
    assert values[:len(expected)] == expected
    assert found.bracketed and abs(found.value - threshold) <= 0.05
    assert len(values) == len(set(values))
    # from the last bracket of width w: ceil(log2(w / tol)) bisections
    width = 32.0 if threshold > 30 else 1.0
    assert len(values) == len(expected) + math.ceil(math.log2(width / 0.1))


def test_doubling_growth_stops_at_max_expand_and_the_lower_limit():
    found = find_threshold(lambda v: False, 30.0, 34.0, growth="doubling", max_expand=3)
    assert not found.bracketed and [v for v, _ in found.evaluations] == [30, 34, 42, 58, 90]
    found = find_threshold(lambda v: True, 30.0, 34.0, growth="doubling", lower_limit=0.0)
    assert not found.bracketed and [v for v, _ in found.evaluations] == [30, 22, 6, 0]
    assert "lower limit" in found.reason
    # "linear" ignores doubling_after: the default search, unchanged
    plain = find_threshold(lambda v: v > 61.0, 30.0, 34.0)
    assert find_threshold(lambda v: v > 61.0, 30.0, 34.0, doubling_after=2) == plain
    assert [v for v, _ in plain.evaluations][:9] == [30 + 4 * k for k in range(9)]


def test_batch_doubling_follows_the_sequential_search():
    limits = np.array([1.5, 33.0, 70.0, 700.0])

    def many(vs):
        return np.where(np.isfinite(vs), vs > limits, False)
    batch = find_thresholds_batch(many, 30.0, 34.0, len(limits), growth="doubling",
                                  doubling_after=2, max_expand=6, lower_limit=1.0)
    sequential = tuple(find_threshold(lambda v, x=x: v > x, 30.0, 34.0, growth="doubling",
                                      doubling_after=2, max_expand=6, lower_limit=1.0)
                       for x in limits)
    assert batch == sequential
    assert [f.bracketed for f in batch] == [True, True, True, False]


def test_threshold_search_rejects_bad_arguments():
    never = lambda v: False  # noqa: E731
    for kwargs in ({"lo": 50.0, "hi": 30.0}, {"lo": 30.0, "hi": math.inf},
                   {"tol": 0.0}, {"step": -1.0}, {"max_expand": -1}, {"lower_limit": 31.0},
                   {"growth": "geometric"}, {"growth": "doubling", "doubling_after": -1}):
        args = {"lo": 30.0, "hi": 50.0} | kwargs
        with pytest.raises(ValueError):
            find_threshold(never, **args)
    with pytest.raises(ValueError, match="shape"):
        find_thresholds_batch(lambda v: np.zeros(2, bool), 30.0, 50.0, 3)
    with pytest.raises(ValueError, match="shape"):
        find_thresholds_batch(lambda v: v > 40, [30.0, 31.0], 50.0, 3)
    with pytest.raises(ValueError, match="n_problems"):
        find_thresholds_batch(lambda v: v > 40, 30.0, 50.0, 0)
