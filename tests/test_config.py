"""Description layer: loading, checking and the one-line errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

import ersa
from ersa.cli import main


def test_example_loads_with_the_reconstructed_data(example):
    s = example.section
    assert s.mass == 17800.0 and s.inertia == 2.10e6 and s.half_width == 15.5
    assert s.stiffness_torsional == pytest.approx(2.10e6 * (2 * math.pi * 0.18985) ** 2)
    assert set(example.dampers) == {"era", "rmd", "memd"}
    era = example.dampers["era"]
    assert era.controller.K1 == ersa.PAPER_GAINS.K1 and era.controller.K2 == ersa.PAPER_GAINS.K2
    assert example.dampers["rmd"].rotor_inertia == pytest.approx(0.5 * 356 * 16)
    assert example.aero.lags.tolist() == [0.2021, 0.5840]
    # docs/theory.md §7: J = I + 2 m_c b_c², J_c = m_c e_c², τ = √(J / k_α),
    # β_c = √(J / (2 J_c)), ε = 2 m_c e_c b_c β_c / J; ε ≈ 0.198, β_c ≈ 39.2 for the example
    n = era.normalisation(s)
    J = s.inertia + 2 * era.mass * era.eccentricity**2
    Jc = era.mass * era.arm_length**2
    beta_c = math.sqrt(J / (2 * Jc))
    assert n.beta_c == pytest.approx(beta_c, rel=1e-12)
    assert n.tau == pytest.approx(math.sqrt(J / s.stiffness_torsional), rel=1e-12)
    assert n.epsilon == pytest.approx(2 * era.mass * era.arm_length * era.eccentricity * beta_c
                                      / J, rel=1e-12)
    assert n.epsilon == pytest.approx(0.198, abs=1e-3)
    assert n.beta_c == pytest.approx(39.2, abs=0.05)


def test_stiffness_may_replace_frequency(example_data, write_config):
    k = 2.10e6 * (2 * math.pi * 0.18985) ** 2
    del example_data["section"]["frequency_torsional"]
    example_data["section"]["stiffness_torsional"] = k
    config = ersa.load_config(write_config(example_data))
    assert config.section.frequency_torsional == pytest.approx(0.18985, rel=1e-12)


@pytest.mark.parametrize("edit, key, problem", [
    (lambda d: d["section"].update(mass=-17800.0), "section.mass", "must be positive"),
    (lambda d: d["dampers"]["era"].update(mass=-1.0), "dampers.era.mass", "must be positive"),
    (lambda d: d["section"].update(inertia=0.0), "section.inertia", "must be positive"),
    (lambda d: d["section"].update(masss=1.0), "section.masss", "unknown key"),
    (lambda d: d["section"].pop("half_width"), "section.half_width", "is missing"),
    (lambda d: d["air"].update(density=float("nan")), "air.density", "must be finite"),
    (lambda d: d["aero"].update(A0=[[1.0, 2.0]]), "aero.A0", "must have shape 2x2"),
    (lambda d: d["aero"].update(D=[[1.0], [2.0]]), "aero.D", "must have shape 2x2"),
    (lambda d: d["aero"].update(R=[0.2, -0.5]), "aero.R", "must be positive"),
    (lambda d: d["dampers"]["era"]["controller"].update(K1=[1.0, 2.0]),
     "dampers.era.controller.K1", "must have shape 4"),
    (lambda d: d["dampers"]["era"].update(type="eraa"), "dampers.era.type", "unknown damper"),
    (lambda d: d["dampers"]["rmd"].update(controller={"type": "pd", "proportional": 1.0,
                                                      "derivative": 1.0}),
     "dampers.rmd.controller.type", "takes a controller of type rate"),
    (lambda d: d["section"].update(stiffness_vertical=1e6), "section.stiffness_vertical",
     "not both"),
])
def test_bad_values_name_file_key_and_problem(example_data, write_config, edit, key, problem):
    edit(example_data)
    path = write_config(example_data)
    with pytest.raises(ersa.ConfigError) as info:
        ersa.load_config(path)
    text = str(info.value)
    assert text.startswith(f"{path}: {key}: ") and problem in text
    assert "\n" not in text


def test_bare_deck_file_without_dampers(example_data, write_config):
    del example_data["dampers"], example_data["aero"]["static"]
    config = ersa.load_config(write_config(example_data))
    assert config.dampers == {} and config.damper() is None
    assert config.static_coefficients is None


def test_damper_choice(example):
    with pytest.raises(ersa.ConfigError, match="several dampers"):
        example.damper()
    assert example.damper("none") is None
    with pytest.raises(ersa.ConfigError, match="no damper 'tmd'"):
        example.damper("tmd")


def test_cli_negative_mass_is_one_line_and_exit_2(example_data, write_config, capsys):
    example_data["section"]["mass"] = -1.0
    path = write_config(example_data)
    assert main(["simulate", str(path), "--damper", "none"]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and "section.mass" in lines[0] and "Traceback" not in captured.err
    assert captured.out == ""


def test_cli_missing_and_invalid_files(tmp_path, capsys):
    assert main(["simulate", str(tmp_path / "absent.toml")]) == 2
    bad = tmp_path / "bad.toml"
    bad.write_text("[section\nmass = 1")
    assert main(["simulate", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "does not exist" in err[0] and "not valid TOML" in err[1]


def test_rfa_round_trips_through_its_table(example):
    table = example.aero.to_table()
    assert table["model"] == "rfa" and np.allclose(table["A0"], example.aero.A0)
    q = example.aero.evaluate(np.array([0.0, 0.3]))
    assert np.allclose(q[0], example.aero.A0)  # Q(0) = A0


def test_only_a_description_that_says_so_is_compared_with_the_paper(example, example_data,
                                                                   write_config):
    from ersa.scenarios import paper_reference

    assert example.paper_example
    assert set(paper_reference(example)) == {"era", "rmd", "memd"}
    # The same numbers without the key: another bridge as far as ersa can tell.
    del example_data["paper_example"]
    other = ersa.load_config(write_config(example_data))
    assert other.paper_example is False and paper_reference(other) is None
    example_data["paper_example"] = "yes"
    with pytest.raises(ersa.ConfigError, match="paper_example: must be true or false"):
        ersa.load_config(write_config(example_data, "bad.toml"))
