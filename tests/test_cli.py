"""The command line end to end: JSON on stdout only, CSV output, damper choice."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import EXAMPLE

from ersa.cli import main


def run_json(capsys, *args):
    assert main(list(args) + ["--json"]) == 0
    captured = capsys.readouterr()
    return json.loads(captured.out), captured.err


def test_simulate_json_has_the_documented_keys(capsys, tmp_path):
    out = tmp_path / "run.csv"
    data, err = run_json(capsys, "simulate", str(EXAMPLE), "--damper", "era", "--v", "45",
                         "--alpha0", "0.0349", "--duration", "120", "--out", str(out))
    assert {"diverged", "t_final", "max_abs", "max_abs_last_tenth", "energy",
            "peak_power"} <= set(data)
    assert data["diverged"] is False and data["t_final"] == 120.0
    assert data["max_abs"]["alpha"] == 0.0349
    # the figures against the written record: max |α| over the last tenth, and Eq. (29)'s
    # E_c = ∫ |M1 γ̇1| + |M2 γ̇2| dt and its peak (docs/theory.md §9) integrated here
    header = out.read_text().splitlines()[0].split(",")
    table = np.loadtxt(out, delimiter=",", skiprows=1)
    column = {name: table[:, i] for i, name in enumerate(header)}
    t = column["t"]
    assert data["max_abs_last_tenth"]["alpha"] == pytest.approx(  # the CSV's 9 digits
        np.max(np.abs(column["alpha"][t >= 108.0])), rel=1e-7)
    assert data["max_abs_last_tenth"]["alpha"] < 1e-3
    power = (np.abs(column["M1"] * column["gamma1_dot"])
             + np.abs(column["M2"] * column["gamma2_dot"]))
    assert data["energy"] == pytest.approx(np.trapezoid(power, t), rel=1e-5)
    assert data["peak_power"] == pytest.approx(np.max(power), rel=1e-6)
    assert "simulating era" in err


def test_simulate_reports_divergence_and_writes_csv(capsys, tmp_path):
    out = tmp_path / "run.csv"
    data, _ = run_json(capsys, "simulate", str(EXAMPLE), "--damper", "none", "--v", "60",
                       "--duration", "600", "--out", str(out))
    assert data["diverged"] is True and data["t_final"] < 600
    table = np.loadtxt(out, delimiter=",", skiprows=1)
    assert table[-1, 0] == data["t_final"] and np.all(np.isfinite(table))


def test_simulate_plain_text_and_cvodes(capsys):
    assert main(["simulate", str(EXAMPLE), "--damper", "rmd", "--duration", "20",
                 "--integrator", "cvodes"]) == 0
    out = capsys.readouterr().out
    assert "rmd at v = 35 m/s: bounded" in out and "gamma_dot" in out


def test_several_dampers_need_a_choice(capsys):
    assert main(["simulate", str(EXAMPLE)]) == 2
    assert "--damper: " in capsys.readouterr().err


def test_installed_console_script_runs():
    proc = subprocess.run([sys.executable, "-m", "ersa.cli", "simulate", str(EXAMPLE),
                           "--damper", "memd", "--duration", "5", "--json"],
                          capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["t_final"] == 5.0
