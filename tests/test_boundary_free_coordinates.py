"""The free-vibration classifier judges the deck, not a damper's free coordinates (issue 23).

On examples/other_bridge.toml the ERA with no controller has freely hinged arms (I_c = 0,
gravity compensated): a large first swing spins them up, and the spinning arms force the
deck at their spin rate long after its free vibration has died out. α's envelope alone read
that forced motion as a limit cycle or growth (a boundary of 19.35 m/s at 0.0873 rad, 27 m/s
at 0.0349 rad). The classifier now asks where a sustained deck motion draws its energy from:
the wind's work on the deck (a conservation law checks it here), or, with a passive damper,
the energy stored in its free coordinates.

Independent expectation: with I_c = 0 the free arm's equation is m e (e γ̈ + b α̈ − ḧ) = 0 at
linear order, so the eccentric mass has no vertical acceleration and the deck does not feel
it: the deck with passive arms flutters at the bare plate's speed, which Theodorsen's
flutter determinant of tests/test_design_issue_bridge.py gives independently of ersa.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from test_design_issue_bridge import SECTION, flutter_speed

import ersa
from ersa.analysis import ResponseClass, classify_response
from ersa.boundary import (
    BoundarySettings,
    aerodynamic_power,
    classify_free_vibration,
    controller_defined,
    flutter_boundary,
    free_vibration,
)
from ersa.models.system import replace_controller

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
OTHER = EXAMPLES / "other_bridge.toml"


@pytest.fixture(scope="module")
def other():
    return ersa.load_config(OTHER)


@pytest.fixture(scope="module")
def v_plate() -> float:
    return flutter_speed(SECTION["mass"])


def _deck_energy(run, section) -> np.ndarray:
    """½ m ḣ² + ½ I α̇² + ½ k_h h² + ½ k_α α² [J/m], from the section's data."""
    w_h = 2 * np.pi * section.frequency_vertical
    w_a = 2 * np.pi * section.frequency_torsional
    return 0.5 * (section.mass * run["h_dot"] ** 2 + section.inertia * run["alpha_dot"] ** 2
                  + section.mass * w_h**2 * run["h"] ** 2
                  + section.inertia * w_a**2 * run["alpha"] ** 2)


def _dissipation(run, section) -> np.ndarray:
    """c_h ḣ² + c_α α̇² [W/m], the structure's viscous damping from the section's data."""
    w_h = 2 * np.pi * section.frequency_vertical
    w_a = 2 * np.pi * section.frequency_torsional
    return (2 * section.mass * section.damping_ratio_vertical * w_h * run["h_dot"] ** 2
            + 2 * section.inertia * section.damping_ratio_torsional * w_a
            * run["alpha_dot"] ** 2)


@pytest.mark.parametrize("speed", [30.0, 69.0])
def test_the_wind_power_closes_the_bare_decks_energy_balance(other, speed):
    """Bare deck: ΔE_deck = ∫ P_aero dt − ∫ (c_h ḣ² + c_α α̇²) dt, sample by sample."""
    run, _ = free_vibration(other, None, speed, 0.05, duration=60.0)
    s = other.section
    p_aero = aerodynamic_power(other)(run)
    p_damp = _dissipation(run, s)
    e = _deck_energy(run, s)
    t = run.time
    flow = np.concatenate([[0.0], np.cumsum(0.5 * np.diff(t) * ((p_aero - p_damp)[1:]
                                                                 + (p_aero - p_damp)[:-1]))])
    scale = np.trapezoid(np.abs(p_aero), t)
    assert np.max(np.abs(e - e[0] - flow)) < 2e-3 * scale


@pytest.mark.parametrize("speed", [18.0, 30.0, 50.0])
def test_spinning_free_arms_do_not_read_as_flutter(other, speed, v_plate):
    """Far below flutter (v_plate = 70.7 m/s) the free arms spin and α's envelope alone
    reads unstable (the old verdict); the deck's energy has fallen below 1e-3 of its start,
    the wind takes energy out of it, and the verdict is decaying."""
    assert speed < 0.75 * v_plate
    run, response = free_vibration(other, "era", speed, 0.0873)
    envelope = classify_response(run.time, run["alpha"], run.diverged)
    assert envelope.unstable  # the symptom of the issue
    assert max(abs(run["gamma1"][-1]), abs(run["gamma2"][-1])) > 2 * np.pi  # the arms spin
    e = _deck_energy(run, other.section)
    assert e[-len(e) // 5:].max() < 1e-3 * e[0]
    assert response.kind == "decaying" and "not self-excited" in response.reason


def test_free_arms_flutter_at_the_plates_speed(other, v_plate):
    """At small amplitude the time-domain boundary of the deck with free arms is the linear
    critical speed of the same description within the bisection's half width (+0.03 m/s
    for the classifier's growth tolerance, docs of ersa.analysis.envelope). That speed is
    the bare deck's to rounding (the free arms decouple at linear order) and the flutter
    determinant's within the RFA's 0.13 % fit error at the flutter frequency. At 0.0873 rad
    the arms spin, at rates that vary erratically with the speed (near 0.24 Hz, the
    flutter frequency, above 64 m/s), and couple their mass (2 % of the deck's) to it: the
    verdicts there are not monotone in v (docs/design.md), but the boundary is no longer
    read a quarter of the way down (19.35 m/s before)."""
    tol = 0.1
    linear = ersa.critical_speed(ersa.build_model(other, "era")).v_crit
    bare = ersa.critical_speed(ersa.build_model(other, None)).v_crit
    assert linear == pytest.approx(bare, rel=1e-9)
    assert linear == pytest.approx(v_plate, rel=2e-3)
    small = flutter_boundary(other, "era", [0.001], BoundarySettings(
        v_range=(66.0, 72.0), tol=tol), workers=1).v_crit[0]
    assert small == pytest.approx(linear, abs=tol / 2 + 0.03)
    large = flutter_boundary(other, "era", [0.0873], BoundarySettings(tol=0.5),
                             workers=1).v_crit[0]
    assert 0.9 * linear < large < linear + 0.5


@pytest.mark.parametrize("damper", ["rmd", "memd", "amd"])
def test_other_passive_dampers_keep_their_linear_boundary(other, damper):
    """RMD, MEMD and AMD with no controller: the boundary at 0.0873 rad
    stays at the linear critical speed of the same description (within the bisection)."""
    tol = 0.2
    linear = ersa.critical_speed(ersa.build_model(other, damper)).v_crit
    result = flutter_boundary(other, damper, [0.0873],
                              BoundarySettings(v_range=(linear - 4, linear + 2), tol=tol),
                              workers=1)
    assert result.v_crit[0] == pytest.approx(linear, abs=tol / 2 + 0.03)


def test_growth_through_a_saturated_actuator_is_fed_by_the_wind_and_still_counts():
    """The paper's ERA law behind a 300 N m/m saturation at 0.0349 rad and 46.5 m/s: the
    torques sit at their limit for about 90 % of the run and the deck grows (it diverges
    after 100 s). The wind gives the deck more than its structure dissipates, and the
    verdict is the envelope's; the energy check itself keeps it, on the same record with
    its inputs blanked out as if the damper had applied none."""
    from ersa.actuator import Actuator

    config = ersa.load_config(EXAMPLES / "great_belt_erection.toml")
    era = dataclasses.replace(config.damper("era"), actuator=Actuator(max_input=(300.0,)))
    run, response = free_vibration(config, era, 46.5, 0.0349, duration=100.0)
    envelope = classify_response(run.time, run["alpha"], run.diverged)
    assert not run.diverged and run.actuator["saturation_fraction"]["M1"] > 0.8
    assert response.kind == envelope.kind == "growing"
    t0, t1 = envelope.fit_window
    window = (run.time >= t0) & (run.time <= t1)
    own = aerodynamic_power(config)(run) - _dissipation(run, config.section)
    assert np.trapezoid(own[window], run.time[window]) > 0
    assert np.any(run["M1"])
    blank = run.outputs.copy()
    for name in ("M1", "M2"):
        blank[:, run.output_names.index(name)] = 0.0
    passive = dataclasses.replace(run, outputs=blank)
    assert classify_free_vibration(config, passive, damper=era).kind == "growing"


def test_the_boundary_stays_where_the_nmpc_terminal_cost_exists(other, monkeypatch):
    """NMPC with terminal_cost = "lyapunov" exists only where its fallback's linear loop is
    stable (the AMD example's: up to the 84.41 m/s divergence). ``ersa verify`` bisects
    from 30–70 m/s and widened to 110 m/s, where the controller refused after minutes. Now
    such speeds are not simulated; a boundary found below them stands, and one that would
    lie above them is None with a note."""
    import ersa.boundary as boundary

    nmpc = ersa.load_controller(EXAMPLES / "amd_nmpc_controller.toml")
    damper = replace_controller(other.damper("amd"), nmpc)
    defined = controller_defined(ersa.build_model(other, damper))
    assert defined(80.0) and not defined(90.0)
    v_true = {"value": 80.0}
    simulated = []

    class Run:
        def __init__(self, speed):
            self.speed = speed

    def fake_batch(model, speeds, duration, x0s, settings=None):
        simulated.extend(float(v) for v in speeds)
        return [Run(float(v)) for v in speeds]

    def fake_classify(config, run, settings=None, *, damper=None, power=None):
        return ResponseClass(
            "growing" if run.speed > v_true["value"] else "decaying", 0.0, 1.0, 1.0, 6)

    monkeypatch.setattr(boundary, "simulate_batch", fake_batch)
    monkeypatch.setattr(boundary, "classify_free_vibration", fake_classify)
    settings = BoundarySettings(tol=0.5)
    found = flutter_boundary(other, damper, [0.0873], settings, workers=1)
    assert found.v_crit[0] == pytest.approx(80.0, abs=0.25) and not any(found.notes)
    assert max(simulated) < 84.5
    v_true["value"] = 100.0
    above = flutter_boundary(other, damper, [0.0873], settings, workers=1)
    assert above.v_crit[0] is None
    assert "not defined" in above.notes[0] and "notes" in above.summary()


def test_verify_lists_the_nmpc_notes_as_warnings(other, monkeypatch):
    """``ersa verify`` with the AMD's NMPC: the boundary's note and the fact that the linear
    speeds are the fallback's (84.41 m/s, the plate's divergence, which holds no damper
    back) come back as warnings; the time-domain runs are replaced by stand-ins here
    (``ersa verify`` on the examples took 865 s and 1316 s wall)."""
    import ersa.verification as verification
    from ersa.boundary import BoundaryResult

    nmpc = ersa.load_controller(EXAMPLES / "amd_nmpc_controller.toml")
    damper = replace_controller(other.damper("amd"), nmpc)

    def fake_boundary(config, damper, alpha0, settings, workers=None):
        return BoundaryResult(tuple(alpha0), (None,), (9,), "amd", settings, None,
                              ("stable up to 84.4 m/s; the controller is not defined",))

    class Scenario:
        criteria = {"J9": 1.0}

        class controlled:
            names = ()

    monkeypatch.setattr(verification, "flutter_boundary", fake_boundary)
    monkeypatch.setattr(verification, "run_scenario", lambda *a, **k: Scenario())
    result = verification.verify_design(other, damper, alpha0=(0.0873,), duration=60.0)
    assert result.v_crit_statespace == pytest.approx(84.41, abs=0.01)
    assert any("alpha0 = 0.0873 rad: stable up to" in w for w in result.warnings)
    assert any("NMPC's fallback law" in w for w in result.warnings)
    assert result.v_crit_boundary == (None,)


def test_a_span_model_keeps_the_envelopes_verdict():
    """A span model's lag states are the modes', so no section work is computed for it."""
    span = ersa.load_config(EXAMPLES / "great_belt_span.toml")
    run, response = free_vibration(span, "era", 30.0, 0.01, duration=30.0)
    assert aerodynamic_power(span)(run) is None
    assert response == classify_response(run.time, run["alpha"], run.diverged)
