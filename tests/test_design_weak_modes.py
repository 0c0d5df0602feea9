"""Designs on bridges whose models have a pole the damper barely reaches (issue 20's
benchmark, bluff30 × MEMD: the real pole of an aerodynamic lag fitted on a measured table),
and what such a pole does to the input peak from the box of initial states. Checked
against numpy's poles of the closed loop, the block structure of the constructed models
and an exponential time march."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from scipy import linalg

import ersa
from ersa.design import DesignSettings, design_models
from ersa.design.requirements import requirements
from ersa.design.tune import NoGainFound, _Loop, box_input_peaks, design_tune, modal_peak

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "other_bridge.toml"
SLOW = -0.0016  # 1/s: the lag pole of bluff30's fit at 35 m/s (reach 5e-4 of the others')
COUPLING = 1e-4


def _march_peak(A: np.ndarray, K: np.ndarray, x0: np.ndarray, step: float,
                duration: float) -> float:
    """max |K x(t)| by the exact exponential march x(t + step) = e^{A step} x(t)."""
    phi = linalg.expm(A * step)
    x, best = x0.copy(), 0.0
    for _ in range(int(duration / step)):
        best = max(best, float(np.max(np.abs(K @ x))))
        x = phi @ x
    return best


def test_modal_peak_keeps_the_crests_where_a_slow_pole_sets_the_horizon():
    """A lightly damped 0.28 Hz oscillation (decay 0.006 1/s) beside a slow real pole
    (decay 0.0013 1/s) that sets the horizon near an hour: the free response's peak by
    modal_peak against a 0.01 s exponential march, and the old fixed 1500-point grid
    (a 2.4 s step against a 3.6 s period) that missed the crests by 10 %."""
    A = np.array([[-0.006, 1.75, 0.0], [-1.75, -0.006, 0.0], [0.0, 0.0, -0.0013]])
    K = np.array([[1.0, 0.3, 2.0]])
    x0 = np.array([0.0, 1.0, 0.1])
    lam, V = np.linalg.eig(A)
    a = (K @ V)[0] * np.linalg.solve(V, x0)
    march = _march_peak(A, K, x0, 0.01, 600.0)  # the envelope is below it by then
    assert modal_peak(lam, a) == pytest.approx(march, rel=2e-4)
    t = np.linspace(1.0, 3600.0, 1500)
    coarse = float(np.abs((a @ np.exp(lam[:, None] * t[None, :])).real).max())
    assert coarse < 0.97 * march  # what the fixed grid gave


def test_box_input_peak_of_a_stiff_and_a_slow_mode_against_a_march():
    """A stiff real pole (−40 1/s, excited hardest), an oscillation and a slow pole: the
    tuner's box peak against the march at 1 ms over the first 2 s and 20 ms after."""
    A = np.array([[-40.0, 0.0, 0.0, 0.0], [0.0, -0.05, 2.0, 0.0], [0.0, -2.0, -0.05, 0.0],
                  [0.0, 0.0, 0.0, -0.002]])
    G = np.array([[[3.0, 1.0, -0.5, 0.7]]])
    loop = _Loop(SimpleNamespace(A=A, state_names=("a", "b", "c", "d")),
                 np.zeros((1, 4, 4)), G)
    corners = ({"a": 1.0, "b": 0.2, "d": 0.3},)
    peak = box_input_peaks([loop], np.array([1.0]), corners)[0]
    x0 = np.array([1.0, 0.2, 0.0, 0.3])
    fast = _march_peak(A, G[0], x0, 1e-3, 2.0)
    x2 = linalg.expm(A * 2.0) @ x0
    slow = _march_peak(A, G[0], x2, 2e-2, 3000.0)
    assert peak == pytest.approx(max(fast, slow), rel=1e-3)


@pytest.fixture(scope="module")
def weak_models():
    """issue 20's bridge (examples/other_bridge.toml, MEMD) at 40, 60 and 75 m/s (bare
    flutter 70.7 m/s), each with an added slow state coupled both ways by 1e-4: its pole
    at SLOW moves by O(1e-8 × gain) under any feedback."""
    config = ersa.load_config(EXAMPLE)
    damper = dataclasses.replace(config.damper("memd"), controller=None)
    out = []
    for m in design_models(config, damper, speeds=[40.0, 60.0, 75.0]):
        n = m.n_states
        A = np.zeros((n + 1, n + 1))
        A[:n, :n] = m.A
        A[n, n] = SLOW
        A[n, m.state_names.index("h")] = COUPLING  # the slow state is driven by heave
        A[m.state_names.index("h_dot"), n] = COUPLING  # and feeds heave back
        out.append(dataclasses.replace(
            m, A=A, B_u=np.vstack([m.B_u, np.zeros((1, m.B_u.shape[1]))]),
            B_w=np.vstack([m.B_w, np.zeros((1, 1))]),
            C_meas=np.hstack([m.C_meas, np.zeros((m.C_meas.shape[0], 1))]),
            state_names=m.state_names + ("slow",)))
    return config, damper, out


def test_default_decay_is_relaxed_at_a_pole_the_damper_barely_reaches(weak_models):
    """Asked for, the decay 0.02 1/s is not met (the pole at −0.0016 1/s does not move),
    and the tuner says it found no gain; by default it is relaxed to half the open
    loop's slowest stable decay at each model, and the design holds it: numpy's poles
    of A + B_u K C at every model, the slow pole where the block structure puts it."""
    config, damper, models = weak_models
    asked = DesignSettings(method="tune", decay_rate=0.02, starts=4)
    with pytest.raises(NoGainFound) as info:
        design_tune(models, asked, damper, config.section,
                    requirements(asked, damper, config.section), None)
    assert info.value.kind == "requirements"
    settings = DesignSettings(method="tune", starts=4)  # the default decay 0.02 1/s
    assert settings.relax_decay and not asked.relax_decay
    out = design_tune(models, settings, damper, config.section,
                      requirements(settings, damper, config.section), None)
    assert "relaxed" in out["status"]
    K = np.asarray(out["controller"].gain)
    names = list(out["controller"].measurements)
    rows = {c["model"]: c for c in out["constraints"] if c["name"].startswith("decay_rate")}
    for m in models:
        open_lam = np.linalg.eigvals(m.A)
        stable = open_lam.real[open_lam.real < 0]
        bound = min(0.02, 0.5 * -stable.max())  # independent of relaxed_decay
        assert rows[m.label]["bound"] == pytest.approx(bound, rel=1e-12)
        cols = [names.index(n) for n in m.measurement_names]
        lam = np.linalg.eigvals(m.A + m.B_u @ K[:, cols] @ m.C_meas)
        assert lam.real.max() <= -bound * (1 - 1e-9)
        assert np.min(np.abs(lam - SLOW)) < 1e-5  # the slow pole did not move
        if m.speed > 70.7:  # past the bare flutter speed: the loop did the work
            assert open_lam.real.max() > 0
        oscillating = lam[np.abs(lam.imag) > 1e-6]
        assert np.min(-oscillating.real / np.abs(oscillating)) >= 0.02 - 1e-6


def test_a_failing_verification_keeps_the_design(tmp_path, monkeypatch, capsys):
    """A verification that cannot finish (here the scenario raising) is reported, flagged,
    beside the design, which is written and printed: its gain is the design's without
    verification (same seed, same models)."""
    import ersa.workflows as workflows
    from ersa.cli import main
    from ersa.design import design_controller
    from ersa.errors import SimulationError

    def fails(*_args, **_kwargs):
        raise SimulationError("the scenario diverged at t = 12 s")

    monkeypatch.setattr(workflows, "verify_against_current", fails)
    path = EXAMPLE
    out = tmp_path / "rmd.toml"
    code = main(["design", str(path), "--damper", "rmd", "--target-speed", "75",
                 "--out", str(out)])
    text = capsys.readouterr()
    assert code == 1
    assert "verification FAILED: the scenario diverged at t = 12 s" in text.out
    assert out.exists()
    import tomllib

    written = tomllib.loads(out.read_text())["controller"]
    config = ersa.load_config(path)
    alone = design_controller(config, "rmd", DesignSettings(target_speed=75.0, verify=False))
    expected = alone.controller.to_table()
    keys = [k for k in expected if "gain" in k]
    assert keys and all(np.allclose(np.asarray(written[k], dtype=float),
                                    np.asarray(expected[k], dtype=float), rtol=1e-9)
                        for k in keys)


def test_a_proven_unreachable_decay_is_relaxed_only_when_it_is_the_default(weak_models):
    """The slow state made exactly unreachable (nothing drives it; it still drives heave):
    the PBH test proves the decay 0.02 1/s unmet at its pole, and names the decay rate.
    By default the LMIs' decay becomes half the slowest stable open-loop decay over the
    design models (numpy's eigenvalues: here the slow pole's, 0.0008 1/s), and the test
    passes; an asked decay, or an unstable unreachable mode, stays refused."""
    from ersa.design.api import _relaxed_for_unreached
    from ersa.design.lmi import unreached_mode
    from ersa.errors import SynthesisInfeasible

    config, damper, models = weak_models
    cut = []
    for m in models:
        A = m.A.copy()
        A[-1, :-1] = 0.0  # no input, state or wind reaches the slow state
        cut.append(dataclasses.replace(m, A=A))
    default = DesignSettings(method="auto")
    req = requirements(default, damper, config.section)
    with pytest.raises(SynthesisInfeasible) as info:
        unreached_mode(cut, req)
    assert info.value.proven and info.value.requirement == "decay_rate"
    relaxed, note = _relaxed_for_unreached(cut, req, default, info.value)
    expected = min(min(0.02, 0.5 * -max(v.real for v in np.linalg.eigvals(m.A) if v.real < 0))
                   for m in cut)
    assert expected == pytest.approx(-0.5 * SLOW, rel=1e-9)
    assert relaxed.decay_rate == pytest.approx(expected, rel=1e-12) and "relaxed" in note
    unreached_mode(cut, relaxed)  # no proof any more
    asked = DesignSettings(method="auto", decay_rate=0.02)
    with pytest.raises(SynthesisInfeasible):
        _relaxed_for_unreached(cut, requirements(asked, damper, config.section), asked,
                               info.value)
    unstable = [dataclasses.replace(m, A=m.A + np.diag([0.0] * (m.n_states - 1) + [0.002]))
                for m in cut]  # the slow pole at +0.0004 1/s: no feedback moves it
    with pytest.raises(SynthesisInfeasible) as again:
        unreached_mode(unstable, req)
    assert again.value.requirement == "stability"
    with pytest.raises(SynthesisInfeasible):
        _relaxed_for_unreached(unstable, req, default, again.value)


def test_the_peak_with_a_free_coordinates_zero_pole_is_finite_and_exact():
    """A pole at λ = 0 (the RMD rotor's free angle in still air) holds its value: the peak
    of u(t) = −1 + 2 e^{−0.1 t} cos 2t is found, against a dense grid in numpy, and a
    rounding-level positive real part (+1e-16) is not called unstable."""
    lam = np.array([1e-16 + 0j, -0.1 + 2j, -0.1 - 2j])
    a = np.array([-1.0, 1.0, 1.0], dtype=complex)
    t = np.linspace(0.0, 200.0, 2_000_001)
    expected = np.abs(-1.0 + 2 * np.exp(-0.1 * t) * np.cos(2 * t)).max()
    # the refinement's spacing sets the accuracy, as in the test above
    assert modal_peak(lam, a) == pytest.approx(expected, rel=2e-4)
    assert expected == pytest.approx(1 + 2 * math.exp(-0.1 * math.pi / 2), rel=1e-3)
