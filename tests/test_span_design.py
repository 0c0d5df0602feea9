"""ersa design and design-device on span models (docs/span.md, "Design on a span model")."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import ersa
from ersa.design import DesignSettings, design_controller, design_models
from ersa.design.api import linear_critical_speeds
from ersa.device import preliminary_design
from ersa.errors import ErsaError, InputError

ROOT = Path(__file__).resolve().parents[1]
SPAN = ROOT / "examples" / "great_belt_span.toml"
MULTI = ROOT / "examples" / "multimode_span.toml"


@pytest.fixture(scope="module")
def span():
    return ersa.load_config(SPAN)


@pytest.fixture(scope="module")
def section():
    return ersa.load_config(ersa.example_path())


@pytest.fixture(scope="module")
def rmd_design(span):
    return design_controller(span, "rmd", DesignSettings(verify=False))


def test_lmi_design_meets_its_requirements_at_every_span_design_model(rmd_design):
    req = rmd_design.requirements
    K = np.array(rmd_design.controller.gain)
    assert rmd_design.controller.measurements == ("h", "alpha", "h_dot", "alpha_dot")
    for model in rmd_design.models:  # the poles by numpy, not by the synthesis
        cols = [rmd_design.controller.measurements.index(n) for n in model.measurement_names]
        poles = np.linalg.eigvals(model.A + model.B_u @ K[:, cols] @ model.C_meas)
        assert -np.max(poles.real) >= req.decay_rate * (1 - 1e-6)
        zeta = -poles.real / np.abs(poles)
        assert np.min(zeta) >= req.min_damping * (1 - 1e-6)
    v = rmd_design.critical_speed
    assert v["statespace"] > v["target"] > v["passive"]
    assert v["statespace"] == pytest.approx(v["pk"], rel=1e-4)


def test_span_design_models_are_the_section_s(span, section):
    """One half-sine pair with the damper over the whole span: the design models on the
    damper's own signals have the section's dynamics (the lag states differ by a basis)."""
    for a, b in zip(design_models(span, "rmd", speeds=[30.0, 45.0]),
                    design_models(section, "rmd", speeds=[30.0, 45.0]), strict=True):
        assert a.state_names == b.state_names and a.measurement_names == b.measurement_names
        ea, eb = (np.sort_complex(np.linalg.eigvals(m.A)) for m in (a, b))
        assert np.max(np.abs(ea - eb)) < 1e-9 * np.max(np.abs(eb))
        assert np.allclose(a.B_u, b.B_u, rtol=1e-9, atol=0)


def test_a_gain_maps_one_to_one_between_section_and_span(span, section, rmd_design):
    designed = dataclasses.replace(span.damper("rmd"), controller=rmd_design.controller)
    on_span = linear_critical_speeds(span, designed, with_pk=False)["statespace"]
    on_section = linear_critical_speeds(section, dataclasses.replace(
        section.damper("rmd"), controller=rmd_design.controller), with_pk=False)["statespace"]
    assert on_span == pytest.approx(rmd_design.critical_speed["statespace"], rel=1e-9)
    assert on_span == pytest.approx(on_section, rel=1e-6)


def test_cli_design_on_a_span_model():
    run = subprocess.run([sys.executable, "-m", "ersa.cli", "design", str(SPAN), "--damper",
                          "rmd", "--no-verify", "--json"], capture_output=True, text=True,
                         cwd=ROOT, timeout=300)
    assert run.returncode == 0, run.stderr
    out = json.loads(run.stdout)
    assert all(c["met"] for c in out["constraints"])
    assert out["critical_speed"]["statespace"] > out["critical_speed"]["passive"]


def test_devices_reading_unlike_signals_are_refused_in_one_line():
    config = ersa.load_config(MULTI)
    with pytest.raises(ErsaError, match="not proportional") as info:
        design_models(config, "memd", speeds=[40.0])
    assert "\n" not in str(info.value)


def test_design_device_on_a_span_model_uses_the_deck_totals(span, section):
    given = {"J9": 5.07e4, "J10": 0.18e4, "J11": 4039.0, "J12": 1.41}
    on_span = preliminary_design(span, "era", gear=80, given=given)
    on_section = preliminary_design(section, "era", 1624.0, gear=80, given=given)
    # ψ = the half sine: one actuator's ∫ψ² dx = L/2, Section 5's rule (Simpson, exact)
    assert on_span.mass == pytest.approx(on_section.mass, rel=1e-9)
    assert on_span.torque == pytest.approx(on_section.torque, rel=1e-9)
    assert on_span.motors == on_section.motors == 3
    # the span model's criteria are the deck's totals: no L/2 on the powers
    assert on_span.mean_power == pytest.approx(given["J9"] / 300.0, rel=1e-12)
    assert on_span.peak_power == pytest.approx(given["J10"], rel=1e-12)
    with pytest.raises(InputError, match="leave out --span"):
        preliminary_design(span, "era", 1624.0, given=given)


def test_design_device_at_a_station_takes_the_device_length():
    config = ersa.load_config(MULTI)
    rmd = config.damper("rmd")
    d = preliminary_design(config, "rmd", given={"J9": 1.0, "J10": 1.0, "J11": 2.0,
                                                 "J12": 1.0})
    assert d.mass == pytest.approx(rmd.mass * 200.0, rel=1e-12)  # length = 200 m
    assert d.torque == pytest.approx(2.0 * 200.0, rel=1e-12)


def test_tune_on_a_span_model_is_the_section_s_design(span, section):
    """The same requirements on the same design models give designs of the same critical
    speed. The multi-start tuner's optimum is local and nonsmooth (models equal to 1e-10
    can end at different points: 51.6 and 52.3 m/s measured), so they agree to 2 %."""
    settings = DesignSettings(method="tune", verify=False)
    result = design_controller(span, "rmd", settings)
    assert result.constraints and all(c["met"] for c in result.constraints)
    v = result.critical_speed
    assert v["statespace"] > v["target"] > v["passive"]
    on_section = design_controller(section, "rmd", settings).critical_speed["statespace"]
    assert v["statespace"] == pytest.approx(on_section, rel=0.02)
