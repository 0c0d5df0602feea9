"""A user's own damper, added without editing ersa: a passive tuned mass damper."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import casadi as ca
import numpy as np
import pytest
from figures import check_scenario_figure

import ersa


@dataclass(frozen=True)
class TunedMass(ersa.Damper):
    """Vertical mass on a spring under the deck's edge at eccentricity e (z downward)."""

    mass: float = ersa.param(unit="kg/m", check="positive")
    stiffness: float = ersa.param(unit="N/m^2", check="positive")
    eccentricity: float = ersa.param(unit="m", check="nonnegative", default=0.0)
    name: str = "tmd"
    controller: object = None
    coordinates: ClassVar[tuple[str, ...]] = ("z",)

    @property
    def total_mass(self) -> float:
        return self.mass

    def kinetic_energy(self, q, section):
        return 0.5 * self.mass * q.rate("z") ** 2

    def potential_energy(self, q, inputs, section):
        attachment = q["h"] + self.eccentricity * ca.sin(q["alpha"])
        return 0.5 * self.stiffness * (q["z"] - attachment) ** 2

    def power(self, q, inputs, motion, section):
        return {"control": ca.SX(0)}


ersa.register_damper("tuned-mass", TunedMass)


def test_registered_damper_loads_and_has_the_analytic_frequencies(example_data, write_config):
    example_data["dampers"] = {"tmd": {"type": "tuned-mass", "mass": 356.0,
                                       "stiffness": 356.0 * (2 * np.pi * 0.1) ** 2}}
    config = ersa.load_config(write_config(example_data))
    model = ersa.build_model(config, "tmd", aerodynamics=False)
    assert model.state_names == ("h", "alpha", "z", "h_dot", "alpha_dot", "z_dot")
    x = ca.SX.sym("x", model.n_states)
    jac = ca.Function("j", [x], [ca.jacobian(model.rhs(x, 0, 0), x)])(np.zeros(6))
    omegas = np.sort(np.abs(np.linalg.eigvals(np.array(jac)).imag))[::2]
    # two-mass chain h–z (e = 0): det([k_h + k - m w², -k], [-k, k - m_d w²]) = 0
    s, k, md = config.section, 356.0 * (2 * np.pi * 0.1) ** 2, 356.0
    mass = np.diag([s.mass, md])
    stiff = np.array([[s.stiffness_vertical + k, -k], [-k, k]])
    expected = np.sqrt(np.sort(np.linalg.eigvals(np.linalg.solve(mass, stiff)).real))
    np.testing.assert_allclose(sorted([*expected, 2 * np.pi * s.frequency_torsional]),
                               omegas, rtol=1e-9)


def test_damper_by_declared_plugin_module(example_data, write_config):
    example_data["plugins"] = {"ext": "test_extension"}
    example_data["dampers"] = {"tmd": {"type": "ext:TunedMass", "mass": 100.0,
                                       "stiffness": 10.0, "eccentricity": 3.0}}
    config = ersa.load_config(write_config(example_data))
    assert isinstance(config.dampers["tmd"], TunedMass)
    assert config.dampers["tmd"].eccentricity == 3.0
    example_data["plugins"]["ext"] = "no_such_module"
    config = ersa.load_config(write_config(example_data))  # nothing imported at load
    with pytest.raises(ersa.ConfigError, match="plugins.ext: importing 'no_such_module'"):
        config.damper("tmd")
    del example_data["plugins"]
    with pytest.raises(ersa.ConfigError, match="dampers.tmd.type: 'ext' is not a declared"):
        ersa.load_config(write_config(example_data))


def _tmd_config(example_data, write_config):
    example_data["dampers"] = {"tmd": {"type": "tuned-mass", "mass": 356.0,
                                       "stiffness": 356.0 * (2 * np.pi * 0.18) ** 2,
                                       "eccentricity": 10.0}}
    return ersa.load_config(write_config(example_data))


def test_a_user_damper_plots_with_panels_of_its_own(example_data, write_config):
    from ersa.boundary import free_vibration
    from ersa.plots import plot_phase_portrait, plot_scenario
    from ersa.scenarios import Scenario, run_scenario

    config = _tmd_config(example_data, write_config)
    scenario = run_scenario(config, "tmd", Scenario(turbulence_intensity=0.1, duration=20.0))
    figure = plot_scenario(scenario)
    check_scenario_figure(figure, scenario)
    for panel in figure.axes:  # α, the mass's motion z, and (passive) its acceleration
        assert panel.get_lines() and panel.get_ylabel()
        assert any(np.ptp(line.get_ydata()) > 0 for line in panel.get_lines())
    labels = [t.get_text() for t in figure.axes[1].get_legend().get_texts()]
    assert labels == ["z"]  # the user gave no units: the name alone, no invented unit
    run, _ = free_vibration(config, "tmd", 30.0, 0.01, duration=10.0)
    portrait = plot_phase_portrait(run)
    assert len(portrait.axes) == 2 and portrait.axes[1].get_lines()


def test_plots_draw_into_given_axes_with_units(example):
    from matplotlib.figure import Figure

    from ersa.plots import plot_scenario
    from ersa.scenarios import Scenario, run_scenario

    result = run_scenario(example, "era", Scenario(turbulence_intensity=0.1, duration=10.0))
    figure = Figure()
    axes = figure.subplots(3, 1)
    assert plot_scenario(result, ax=axes) is figure and len(figure.axes) == 3
    check_scenario_figure(figure, result)
    assert axes[1].get_ylabel() == "damper displacement [rad]"
    assert axes[2].get_ylabel() == "control signal [N m/m]"
    names = {t.get_text() for t in axes[2].get_legend().get_texts()}
    assert {"Mc1 [N m/m]", "Mc2 [N m/m]"} <= names
    with pytest.raises(ValueError, match="needs 3 axes"):
        plot_scenario(result, ax=axes[:2])


def test_importing_the_plots_chooses_no_backend():
    import os
    import subprocess
    import sys

    code = ("import matplotlib, sys; before = matplotlib.get_backend(); import ersa.plots; "
            "print('matplotlib.pyplot' in sys.modules, matplotlib.get_backend() == before)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, env={**os.environ, "MPLBACKEND": "svg"}).stdout.split()
    assert out == ["False", "True"]


EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def test_example_plugin_is_imported_only_when_its_damper_is_selected(tmp_path):
    """examples/active_mass_damper.toml declares its damper's file in [plugins]; the file is
    found relative to the description (here a copy elsewhere) and imported on selection."""
    import shutil
    import sys

    for name in ("active_mass_damper.toml", "active_mass_damper.py"):
        shutil.copy(EXAMPLES / name, tmp_path / name)
    config = ersa.load_config(tmp_path / "active_mass_damper.toml")
    before = set(sys.modules)
    assert list(config.dampers) == ["amd"]
    assert not [m for m in set(sys.modules) - before if m.startswith("ersa_plugin_")]
    damper = config.damper("amd")
    assert isinstance(damper, ersa.Damper) and type(damper).__name__ == "ActiveMassDamper"
    assert [m for m in set(sys.modules) - before if m.startswith("ersa_plugin_")]
    (tmp_path / "active_mass_damper.py").unlink()
    again = ersa.load_config(tmp_path / "active_mass_damper.toml")
    with pytest.raises(ersa.ConfigError, match="plugins.amd: file .* does not exist"):
        again.damper("amd")


def test_a_user_damper_goes_through_both_flutter_methods_and_the_boundary(example_data,
                                                                          write_config):
    """The TMD, known only by its energies, through flutter (state space against p-k) and
    the free-vibration boundary, whose small-amplitude speed is the linear one."""
    from ersa.boundary import BoundarySettings, flutter_boundary
    from ersa.flutter import critical_speed, pk_critical_speed

    config = _tmd_config(example_data, write_config)
    linear = critical_speed(ersa.build_model(config, "tmd"))
    pk = pk_critical_speed(config, "tmd")
    assert linear.v_crit == pytest.approx(pk.v_crit, rel=5e-3)
    assert linear.critical_mode == pk.critical_mode  # the same mode, named the same way
    boundary = flutter_boundary(config, "tmd", [0.0035], BoundarySettings(
        v_range=(30.0, 60.0), tol=0.05, duration=300.0), workers=1)
    # the linear speed with the bisection's documented low bias (tol and growth tolerance)
    assert boundary.v_crit[0] == pytest.approx(linear.v_crit, abs=0.3)
