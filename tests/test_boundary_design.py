"""``ersa design --method boundary``: the nonlinear stage as a design method."""

from __future__ import annotations

import dataclasses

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


@pytest.mark.slow
def test_era_design_with_no_options_beats_the_papers_gains(example):
    """`ersa design CONFIG --damper era` with no options: at least the paper's gains
    (the example's controller) at every amplitude of Table 1, with no more J9."""
    from ersa.workflows import design_and_verify

    result = design_and_verify(example, "era", DesignSettings(verify=False))
    assert result.settings.method == "boundary"
    assert all(r >= 1.0 for r in result.boundary["ratios"]), result.boundary["ratios"]
    assert result.boundary["energy_ratio"] <= 1.0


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
