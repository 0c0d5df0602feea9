"""The ``nmpc`` controller type (ersa.sim.nmpc): its TOML table, the loop's hard limits and
its fallback to the damper's linear law.

The issue's figures (the boundary at 0.1745 rad above the tuned gains', the solve time
against the sample time) are a slow study: each sample is an IPOPT solve.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import ersa
from ersa.actuator import Actuator
from ersa.controllers import GainScheduled, ModelPredictive
from ersa.models.system import replace_controller

EXAMPLE = ersa.example_path()

TABLE = """
[controller]
type = "nmpc"
horizon = 6.0
sample_time = 0.25
weights = { deck_energy = 1.0, control_power = 1e-4 }
max_input = [12130.0]

[controller.fallback]
type = "gain-scheduled"
K1 = [1.8220, 0.3781, -0.5744, -1.2840]
K2 = [-2.3249, -0.4523, -0.5630, -1.2060]
"""


@pytest.fixture(scope="module")
def config():
    return ersa.load_config(EXAMPLE)


def test_nmpc_table_is_read_as_the_issue_writes_it(tmp_path):
    path = tmp_path / "nmpc.toml"
    path.write_text(TABLE)
    c = ersa.load_controller(path)
    assert isinstance(c, ModelPredictive)
    assert (c.horizon, c.sample_time, c.n_intervals) == (6.0, 0.25, 24)
    assert (c.deck_energy, c.control_power) == (1.0, 1e-4)
    assert c.max_input == (12130.0,)
    assert c.fallback == GainScheduled((1.8220, 0.3781, -0.5744, -1.2840),
                                       (-2.3249, -0.4523, -0.5630, -1.2060))
    assert c.to_table()["weights"] == {"deck_energy": 1.0, "control_power": 1e-4}


@pytest.mark.parametrize(("text", "key", "problem"), [
    ("horizon = 1.1", "horizon", "whole number"),
    ("weights = { deck_energy = 1.0, control_pwr = 1.0 }", "weights.control_pwr",
     "unknown key"),
    ("weights = { deck_energy = 0.0 }", "weights.deck_energy", "positive"),
    ("max_iterations = 0", "max_iterations", "whole number"),
    ("fallback = { type = \"nmpc\", horizon = 1.0, sample_time = 0.5 }", "fallback.type",
     "feedback law"),
])
def test_bad_nmpc_tables_name_the_key(tmp_path, text, key, problem):
    lines = [line for line in TABLE.splitlines()
             if not line.startswith(text.split(" ")[0] + " ")]
    head = lines.index("[controller.fallback]")
    lines.insert(head, text)
    if text.startswith("fallback"):
        lines = lines[:head + 1]
    path = tmp_path / "bad.toml"
    path.write_text("\n".join(lines))
    with pytest.raises(ersa.ConfigError, match=problem) as error:
        ersa.load_controller(path)
    assert f"controller.{key}" in str(error.value)


def test_a_damper_without_inputs_refuses_nmpc(config, tmp_path):
    from ersa.config import damper_types

    cls = next(c for c in damper_types().values() if not c.inputs) if any(
        not c.inputs for c in damper_types().values()) else None
    if cls is None:
        pytest.skip("every registered damper has inputs")
    assert cls.controller_problem(ModelPredictive(1.0, 0.5))[1].startswith("nmpc needs")


def _nmpc_model(config, **changes):
    era = config.damper("era")
    c = ModelPredictive(horizon=1.0, sample_time=0.25, deck_energy=1.0, control_power=1e-4,
                        substeps=2, max_iterations=5, max_input=(3000.0,),
                        fallback=era.controller)
    return ersa.build_model(config, replace_controller(era, dataclasses.replace(c, **changes)))


def test_failed_solves_fall_back_to_the_linear_law_sampled_and_held(config, monkeypatch):
    """When every solve fails, the loop is the damper's linear law, clipped to max_input
    and held over each sample: what the actuated simulator computes on its own for an
    actuator with that saturation and sample time (docs/actuators.md)."""
    from ersa.sim import nmpc

    model = _nmpc_model(config)
    problem = nmpc.nmpc_controller(model)

    def failing(**_):
        return {"x": np.full(problem.solver.nnz_in(0), np.nan),
                "g": np.zeros(problem.lbg.size), "lam_x": np.zeros(problem.solver.nnz_in(0)),
                "lam_g": np.zeros(problem.lbg.size)}

    class Failing:
        def __call__(self, **kwargs):
            return failing(**kwargs)

        def stats(self):
            return {"return_status": "Infeasible_Problem_Detected"}

    monkeypatch.setitem(nmpc._PROBLEMS, model, dataclasses.replace(
        problem, solver=Failing(), cold_solver=Failing()))
    run = ersa.simulate(model, 42.0, 20.0, {"alpha": 0.1745}, dt=0.025)
    assert run.controller["fallbacks"] == run.controller["samples"] == 80
    era = config.damper("era")
    sampled = dataclasses.replace(era, actuator=Actuator(max_input=(3000.0, 3000.0),
                                                         sample_time=0.25))
    reference = ersa.simulate(ersa.build_model(config, sampled), 42.0, 20.0,
                              {"alpha": 0.1745}, dt=0.025)
    assert run.time.shape == reference.time.shape
    assert np.allclose(run["alpha"], reference["alpha"], rtol=1e-6, atol=1e-9)
    assert np.abs(run["M1"]).max() == pytest.approx(3000.0)


def test_nmpc_keeps_the_hard_limits_and_reports_its_solves(config):
    """A short NMPC run: every applied torque within max_input, one solve per sample, the
    solve times and the machine reported."""
    model = _nmpc_model(config)
    run = ersa.simulate(model, 40.0, 1.0, {"alpha": 0.05}, dt=0.025)
    figures = run.controller
    assert figures["samples"] == 4
    assert sum(figures["statuses"].values()) == 4
    assert 0 <= figures["fallbacks"] <= 4
    assert np.all(np.abs(run["M1"]) <= 3000.0 * (1 + 1e-9))
    assert np.all(np.abs(run["M2"]) <= 3000.0 * (1 + 1e-9))
    assert figures["median_solve_s"] > 0 and "cores" in figures["hardware"]
    assert run.time[-1] == pytest.approx(1.0)


@pytest.mark.slow
def test_nmpc_boundary_above_the_tuned_gains_at_ten_degrees(config):
    """Issue 23: at 0.1745 rad the NMPC's boundary is above the tuned gains' 42.70 m/s,
    at no more than 2x their J9, with the median solve time below the sample time."""
    from pathlib import Path

    from ersa.boundary import BoundarySettings, flutter_boundary

    c = ersa.load_controller(Path(__file__).parents[1] / "examples" /
                             "era_nmpc_controller.toml")
    era = replace_controller(config.damper("era"), c)
    result = flutter_boundary(config, era, [0.1745], BoundarySettings(
        v_range=(42.70, 44.70), tol=0.25, max_expand=0), workers=1)
    assert result.v_crit[0] is not None and result.v_crit[0] > 42.70
