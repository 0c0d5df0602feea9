"""p-k (on Theodorsen's closed form or the description's RFA) against the state space (on
the RFA) for controlled decks: both linear methods must find the same critical speed
within the 0.5 % of ``ersa verify``, the same kind of instability and the same mode."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from test_design import OTHER_BRIDGE

import ersa
from ersa.design import DesignSettings, design_controller
from ersa.flutter import critical_speed, pk_critical_speed
from ersa.models.aerodata import config_rfa
from ersa.verification import method_disagreement

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"

# a bridge not in the repository: B = 26 m, a lighter, stiffer deck than the example's or
# test_design's other bridge (whose description it follows), other damper sizes
NEW_BRIDGE = {**OTHER_BRIDGE,
              "section": {"mass": 12000.0, "inertia": 1.1e6, "half_width": 13.0,
                          "frequency_vertical": 0.21, "frequency_torsional": 0.43},
              "aero": {"model": "theodorsen"},
              "dampers": {"rmd": {"type": "rmd", "mass": 260.0, "radius": 2.5},
                          "amd": {**OTHER_BRIDGE["dampers"]["amd"], "mass": 240.0,
                                  "lever_arm": 9.5, "frequency": 0.43,
                                  "force_limit": 15000.0}}}


@pytest.fixture(scope="module")
def new_bridge(tmp_path_factory):
    return ersa.load_config(write_bridge(tmp_path_factory.mktemp("bridge"), NEW_BRIDGE))


def write_bridge(folder: Path, data: dict) -> Path:
    from ersa.io import toml_dumps

    (folder / "new_bridge.toml").write_text(toml_dumps(data))
    return folder / "new_bridge.toml"


def both_methods(config, damper, v_range=(1.0, 250.0)):
    ss = critical_speed(ersa.build_model(config, damper), v_range=v_range)
    pk = pk_critical_speed(config, damper, v_range=v_range)
    return ss, pk


def test_theodorsen_rfa_has_the_plates_static_limit(new_bridge):
    """Q(0) of the plate is [[0, −2], [0, 1]] (C(0) = 1): the fit's A0 is prescribed to
    it, so static divergence does not hang on the fit's extrapolation below v_red = 20."""
    rfa = config_rfa(new_bridge)
    np.testing.assert_allclose(rfa.A0, [[0.0, -2.0], [0.0, 1.0]], atol=1e-12)
    np.testing.assert_allclose(rfa.evaluate(1e-9).real, new_bridge.aero.transfer(1e-9).real,
                               atol=1e-6)


@pytest.mark.parametrize("damper", ["rmd", "amd"])
def test_methods_agree_on_an_lmi_controlled_deck(new_bridge, damper):
    result = design_controller(new_bridge, damper, DesignSettings(
        initial_state=(("alpha", 0.02),), max_input=2.0e5 if damper == "rmd" else None,
        verify=False))
    controlled = dataclasses.replace(new_bridge.damper(damper), controller=result.controller)
    ss, pk = both_methods(new_bridge, controlled)
    bare = pk_critical_speed(new_bridge, None, v_range=(1.0, 250.0)).v_crit
    assert pk.v_crit > 1.15 * bare  # the controller matters: the case is not the bare deck
    assert ss.v_crit == pytest.approx(pk.v_crit, rel=0.005), (ss.message, pk.message)
    assert ss.kind == pk.kind and ss.critical_mode == pk.critical_mode
    assert method_disagreement(ss, pk) is None
    if pk.kind == "divergence":
        # the plate's Q(0) has no moment from heave (Q_αh(0) = 0): the moment equation is
        # the one that loses its stiffness, whatever heave the lift bends in
        assert pk.critical_mode == "torsion 1"
        # p-k's static determinant is exact: det(K_eff(v_D)) = 0 of the closed loop at
        # k → 0, checked here by the state space's own matrix at the p-k speed (one
        # real root through zero, within the tolerance of both searches)
        from ersa.flutter.statespace import coupled_states, state_matrices

        model = ersa.build_model(new_bridge, controlled)
        for v, sign in ((0.995 * pk.v_crit, -1.0), (1.005 * pk.v_crit, 1.0)):
            A = state_matrices(model, v)[0]
            keep = coupled_states(state_matrices(model, 100.0)[0])
            values = np.linalg.eigvals(A[np.ix_(keep, keep)])
            real = values[np.abs(values.imag) < 1e-9].real
            assert (np.max(real) > 0) == (sign > 0), (v, real)


def test_methods_agree_on_the_active_mass_damper_example():
    config = ersa.load_config(EXAMPLES / "active_mass_damper.toml")
    result = design_controller(config, "amd", DesignSettings(verify=False))
    controlled = dataclasses.replace(config.damper("amd"), controller=result.controller)
    ss, pk = both_methods(config, controlled, (1.0, 150.0))
    assert ss.v_crit == pytest.approx(pk.v_crit, rel=0.005), (ss.message, pk.message)
    assert ss.kind == pk.kind and ss.critical_mode == pk.critical_mode
    # the flutter that follows is in both methods too (same RFA, p-k exact at Re p = 0)
    assert ss.v_flutter == pytest.approx(pk.v_flutter, rel=0.005)
    assert pk.v_crit > 1.15 * pk_critical_speed(config, None).v_crit


def test_a_disagreement_names_each_methods_critical_mode():
    config = ersa.load_config(ersa.example_path())
    ss = critical_speed(ersa.build_model(config, None))        # bare: 39.1 m/s, torsion 1
    pk = pk_critical_speed(config, "rmd")                      # controlled: ~49.7 m/s
    text = method_disagreement(ss, pk)
    assert text is not None
    assert f"statespace: flutter at {ss.frequency_hz:.4f} Hz of {ss.critical_mode} at " \
           f"{ss.v_crit:.2f} m/s" in text
    assert f"pk: flutter at {pk.frequency_hz:.4f} Hz of {pk.critical_mode}" in text
    assert math.isclose(ss.v_crit, 39.1, rel_tol=0.01)


def test_the_fit_note_gives_the_rfas_error_at_the_critical_point(new_bridge):
    from ersa.models.aerodata import aero_fit
    from ersa.verification import _fit_note

    ss = critical_speed(ersa.build_model(new_bridge, None), v_range=(1.0, 250.0))
    k = 2 * math.pi * ss.frequency_hz * new_bridge.section.half_width / ss.v_crit
    error = aero_fit(new_bridge.aero, new_bridge.section, new_bridge.air).error_at(k)
    note = _fit_note(new_bridge, ss)
    assert f"k = {k:.3g} is {100 * error:.2f} % (inside" in note
    # the plate's closed form against the RFA, independently: the same figure
    exact = new_bridge.aero.transfer(k)
    rfa = config_rfa(new_bridge)
    scale = np.abs(new_bridge.aero.derivatives().transfer_matrix()).max(axis=0)
    assert np.max(np.abs(rfa.evaluate(k) - exact) / scale) == pytest.approx(error, rel=1e-9)
    assert _fit_note(ersa.load_config(ersa.example_path()), ss) == ""  # an RFA: no fit


def test_pk_warns_of_a_root_it_does_not_follow():
    """A synthetic A(v): an oscillating mode p-k follows (stable), and a real pair
    σ ± √((5 − v)/100), σ = −0.5 + 0.1 v, that turns into σ ± i√((v − 5)/100) above
    5 m/s and grows above 5 m/s: first seen growing at the sweep's 5.5 m/s."""
    from ersa.flutter.pk import _untracked_growth
    from ersa.flutter.tracking import Assignment, Modes

    def matrices(v, k):
        sigma = -0.5 + 0.1 * v
        A = np.zeros((4, 4))
        A[:2, :2] = [[0.0, 1.0], [-1.0, -0.1]]
        A[2:, 2:] = [[sigma, 1.0], [(5.0 - v) / 100.0, sigma]]
        return np.repeat(A[None], np.size(k), axis=0)

    def k_of(p, v):
        return np.abs(p.imag) / v

    speeds = np.arange(1.0, 10.01, 0.5)
    followed = np.linalg.eigvals(matrices(1.0, [0.1])[0][:2, :2])
    tracked = np.tile(followed[followed.imag > 0], (speeds.size, 1))
    def step(v, modes):  # the roots as found, converged
        converged = np.ones(modes.values.size, bool)
        return Modes(modes.values, modes.vectors, converged), Assignment(True)

    found = _untracked_growth(speeds, tracked, step, matrices, k_of)
    assert found == 5.5
    assert _untracked_growth(speeds[:8], tracked[:8], step, matrices,
                             k_of) is None  # up to 4.5 m/s: still real
