"""The closed-loop verification module: two methods, the boundary, a scenario, checks."""

from __future__ import annotations

import json

import pytest
from reference_solvers import linear_j3

import ersa
from ersa.cli import main
from ersa.scenarios import Scenario, run_scenario
from ersa.verification import verify_design

EXAMPLE = str(ersa.example_path())


def test_paper_gains_pass_every_check(example):
    result = verify_design(example, "era", alpha0=[0.0035, 0.1745], duration=300.0,
                           turbulence_intensity=0.01)
    names = [c.name for c in result.checks]
    assert "p-k against state space [m/s]" in names and len(result.checks) == 4
    assert result.passed
    assert result.v_crit_pk == pytest.approx(result.v_crit_statespace, rel=0.005)
    # J3 of its scenario against scipy's lsim of the linearised loops driven by the same
    # record (linear at Tu = 1 %: measured 1.2 % apart over 300 s; the paper: 0.30)
    record = run_scenario(example, "era", Scenario(turbulence_intensity=0.01, duration=300.0))
    assert result.criteria["J3"] == pytest.approx(linear_j3(example, "era", record), rel=0.02)


def test_a_weaker_controller_fails_the_papers_check(tmp_path, capsys):
    weak = tmp_path / "weak.toml"
    weak.write_text('[controller]\ntype = "rate"\ngain = 20.0\n')
    assert main(["verify", EXAMPLE, "--damper", "rmd", "--controller", str(weak),
                 "--alpha0", "0.0349", "--duration", "60", "--strict", "--json"]) == 1
    data = json.loads(capsys.readouterr().out)
    assert data["passed"] is False
    failed = [c for c in data["checks"] if not c["passed"]]
    assert failed and failed[0]["name"] == "linear v_crit [m/s]"
    assert failed[0]["value"] < failed[0]["expected"]  # less gain, less gain in speed
    out = tmp_path / "verify.md"
    assert main(["verify", EXAMPLE, "--damper", "memd", "--alpha0", "0.0349", "--duration",
                 "60", "--out", str(out)]) == 0
    row = next(line for line in out.read_text().splitlines()
               if line.startswith("| linear v_crit [m/s] |"))
    cells = [cell.strip() for cell in row.strip("|").split("|")]
    # Table 2: J1 = 27.2 % over the bare deck's 39.1 m/s; measured 49.96 m/s (0.4 %)
    assert float(cells[2]) == pytest.approx(39.1 * 1.272, abs=0.01)
    assert float(cells[1]) == pytest.approx(39.1 * 1.272, rel=0.006) and cells[-1] == "pass"
