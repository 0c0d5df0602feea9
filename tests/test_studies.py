"""Long studies, left out of the default run: ``python -m pytest -m slow``."""

from __future__ import annotations

import json

import pytest

import ersa
from ersa.cli import main
from ersa.paper import TABLE1

pytestmark = pytest.mark.slow


def test_full_reproduction_matches_the_paper(tmp_path, capsys, golden, printed):
    assert main(["reproduce", "--out", str(tmp_path), "--json"]) == 0
    results = json.loads((tmp_path / "results.json").read_text())
    speeds = results["critical_speeds"]["statespace"]
    for damper, text in golden["linear_critical_speed"].items():
        printed(speeds[damper], text, f"reproduce: v_crit of {damper}")
    assert speeds["none"] == pytest.approx(39.1, abs=0.05)  # the calibration target
    table1 = results["table1"]["paper gains"]["v_crit"]
    printed(table1, golden["table1"]["v_crit"], "reproduce: Table 1")
    for got, paper in zip(table1, TABLE1["v_crit"], strict=True):
        assert got == pytest.approx(paper, rel=0.01)
    d = results["table2"]["dampers"]
    printed([d["rmd"]["J9"][i] / d["era"]["J9"][i] for i in range(3)],
            golden["table2"]["j9_rmd_over_era"], "reproduce: J9 RMD/ERA")
    printed([d["memd"]["J9"][i] / d["era"]["J9"][i] for i in range(3)],
            golden["table2"]["j9_memd_over_era"], "reproduce: J9 MEMD/ERA")


def test_tuning_study(capsys):
    example = str(ersa.example_path())
    assert main(["design-lmi", example, "--damper", "era", "--tune", "--json",
                 "--no-boundary"]) == 0
    tune = json.loads(capsys.readouterr().out)["tune"]
    # the nonlinear stage from the paper's gains (the preset that replaced the LMI grid):
    # its figures are the exact boundary and J9 of both, so the result is never worse
    assert tune["score"] >= 1.0 and tune["energy_ratio"] <= 1.0
    assert len(tune["v_crit"]) == len(tune["reference_v_crit"]) == 5
    # the start's boundary is the paper's gains': Table 1 within 1 % (measured 0.9 %)
    assert tune["reference_v_crit"] == pytest.approx(TABLE1["v_crit"], rel=0.01)
