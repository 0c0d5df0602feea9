"""``ersa design --method boundary``: the nonlinear stage as a design method."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import ersa
from ersa.boundary import BoundarySettings, flutter_boundary
from ersa.design import DesignSettings, design_controller
from ersa.errors import InputError
from ersa.scenarios import Scenario, run_scenario

SHORT = DesignSettings(method="boundary", start="current", alpha0=(0.1745,), duration=60.0,
                       evaluations=2, verify=False)


def test_bad_start_and_budget_are_refused():
    with pytest.raises(InputError, match="start must be one of"):
        DesignSettings(start="best")
    with pytest.raises(InputError, match="energy_budget"):
        DesignSettings(energy_budget=0.0)


def test_boundary_method_reports_what_the_boundary_and_scenario_commands_give(example):
    """The reported Table (design and start) is what :func:`flutter_boundary` and
    :func:`run_scenario` give for the written controller on the plain model, and the
    budget's row says whether J9 stayed within it."""
    result = design_controller(example, "era", SHORT)
    table = result.boundary
    assert table["start"] == "current controller" and table["alpha0"] == [0.1745]
    era = example.dampers["era"]
    boundary = BoundarySettings(duration=60.0)
    for controller, key, j9 in ((result.controller, "v_crit", "J9"),
                                (era.controller, "reference_v_crit", "reference_J9")):
        damper = dataclasses.replace(era, controller=controller)
        v = flutter_boundary(example, damper, (0.1745,), boundary, workers=1).v_crit
        assert table[key] == pytest.approx(list(v), abs=1e-9)
        assert table[j9] == pytest.approx(run_scenario(
            example, damper, Scenario(turbulence_intensity=0.05, duration=60.0))
            .criteria["J9"], rel=1e-9)
    budget = result.constraints[0]
    assert budget["met"] == (table["J9"] / table["reference_J9"] <= 0.9)
    assert result.status in ("improved", "start kept")


def march(config, damper, speeds, alpha0s, duration: float, dt: float = 0.02):
    """α(t) of free vibrations in smooth flow, one per (speed, α0), by a classical RK4
    written here on the model's right-hand side ``rhs(x, 0, v)`` (all runs in one mapped
    call per stage): not ersa's compiled integrator, its envelope classifier or its
    bisection. A run whose |α| passes 1 rad is stopped (NaN from then on)."""
    model = ersa.build_model(config, damper)
    n = len(speeds)
    f = model.rhs.map(n)
    x = np.column_stack([model.initial_state(alpha=a) for a in alpha0s])
    w, v = np.zeros((1, n)), np.asarray(speeds, dtype=float)[None, :]
    i = model.index("alpha")
    steps = int(round(duration / dt))
    alpha = np.full((steps + 1, n), np.nan)
    alpha[0] = x[i]
    live = np.ones(n, dtype=bool)
    for k in range(steps):
        def g(y):
            return np.asarray(f(y, w, v))
        k1 = g(x)
        k2 = g(x + 0.5 * dt * k1)
        k3 = g(x + 0.5 * dt * k2)
        k4 = g(x + dt * k3)
        x = x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        live &= np.abs(x[i]) < 1.0
        x[:, ~live] = 0.0  # a stopped run stays at rest (its record is NaN)
        alpha[k + 1, live] = x[i, live]
    return np.arange(steps + 1) * dt, alpha


def envelope_ratio(t, alpha, duration: float) -> np.ndarray:
    """Largest |α| over the last fifth of each run over that of its second fifth (after
    the transient); inf for a run stopped at |α| = 1 rad. Below 1: the vibration decays."""
    stopped = np.isnan(alpha).any(axis=0)
    kept = np.nan_to_num(np.abs(alpha))
    first = np.max(kept[(t >= 0.2 * duration) & (t < 0.4 * duration)], axis=0)
    last = np.max(kept[t >= 0.8 * duration], axis=0)
    return np.where(stopped, np.inf, last / np.maximum(first, 1e-300))


def test_the_stages_boundary_holds_in_an_independent_time_march(example):
    """The boundary the stage reports for its design (a short stage: one amplitude, 60 s
    runs) separates decaying from growing free vibrations in a plain RK4 march written in
    this test: 1 m/s below it α decays, 1 m/s above it does not."""
    result = design_controller(example, "era", dataclasses.replace(SHORT, evaluations=14))
    assert result.boundary["evaluations"] >= 10  # COBYLA ran (it needs 8 + 2 points first)
    v = result.boundary["v_crit"][0]
    designed = dataclasses.replace(example.dampers["era"], controller=result.controller)
    t, alpha = march(example, designed, [v - 1.0, v + 1.0], [0.1745] * 2, 60.0)
    below, above = envelope_ratio(t, alpha, 60.0)
    assert below < 1.0 < above, (v, below, above)


@pytest.mark.slow
def test_era_design_with_no_options_beats_the_papers_gains(example):
    """`ersa design CONFIG --damper era` with no options (the linear design, then the
    boundary stage): every amplitude of Table 1 above the paper's published v_crit^c
    (ersa.paper.TABLE1) and +2 % above the paper's gains (the example's controller) as
    computed here, at no more than 0.9 of their J9 (issue 20's target). The design's
    boundary is confirmed by a plain RK4 march written in this test: 0.3 m/s below it
    every free vibration decays, 0.3 m/s above it none does."""
    from ersa.paper import TABLE1
    from ersa.workflows import design_and_verify

    result = design_and_verify(example, "era", DesignSettings(verify=False))
    table = result.boundary
    assert result.settings.method == "boundary"
    assert table["alpha0"] == list(TABLE1["alpha0"])
    # the published bar (Table 1 of the paper), not ersa's own figures
    assert all(v >= p for v, p in zip(table["v_crit"], TABLE1["v_crit"], strict=True)), \
        (table["v_crit"], TABLE1["v_crit"])
    assert min(table["ratios"]) >= 1.02, table["ratios"]
    assert table["energy_ratio"] <= 0.9
    designed = dataclasses.replace(example.dampers["era"], controller=result.controller)
    a0 = list(TABLE1["alpha0"])
    speeds = [v + dv for dv in (-0.3, 0.3) for v in table["v_crit"]]
    t, alpha = march(example, designed, speeds, a0 + a0, 300.0)
    ratio = envelope_ratio(t, alpha, 300.0)
    assert np.all(ratio[:5] < 1.0) and np.all(ratio[5:] > 1.0), ratio


def test_boundary_method_prints_its_table_from_the_command_line(capsys):
    """The printed (not --json) report of the boundary stage: it names the target's bound
    (a KeyError once ended the default ERA design after its whole run)."""
    from ersa.cli import main

    code = main(["design", str(ersa.example_path()), "--damper", "era", "--method", "boundary",
                 "--start", "current", "--alpha0", "0.1745", "--duration", "60",
                 "--evaluations", "2", "--no-verify"])
    out = capsys.readouterr().out
    assert code == 0
    assert "target - m/s (none: the stage maximises the boundary)" in out
    assert "boundary stage (2 evaluations" in out
