"""The amplitude-dependent boundary (Table 1), parallel and resumed sweeps, the preliminary
design and the end-to-end reproduction."""

from __future__ import annotations

import json
from concurrent.futures import ProcessPoolExecutor

import independent
import numpy as np
import pytest
from figures import (
    check_derivatives_figure,
    check_label,
    check_line,
    check_png,
    check_scenario_figure,
    data_lines,
    panels,
    record,
)

import ersa
from ersa.boundary import BoundarySettings, flutter_boundary, free_vibration
from ersa.cli import main
from ersa.device import preliminary_design
from ersa.paper import TABLE1


@pytest.fixture(scope="module")
def table1(example):
    return flutter_boundary(example, "era", workers=1)


# Table 1 of the paper, typed here from the paper (not from ersa.paper)
PAPER_TABLE1 = {"alpha0": [0.0035, 0.0175, 0.0349, 0.0873, 0.1745],
                "v_crit": [53.9, 52.6, 50.2, 43.2, 41.8]}
HALF_SPAN = 1624 / 2  # m: a half-sine mode's generalised quantities are per-length × L/2


def test_table1_meets_the_paper_and_pins_today(table1, golden, printed):
    """Against the paper within 0.9 % (measured: at most 0.84 %, 0.35 m/s: ersa bisects the
    growth of RK4 runs, the paper raised v "gradually"); the 2-decimal figures of
    tests/golden.toml are a regression pin of today's output."""
    figures = golden["table1"]
    assert list(table1.alpha0) == figures["alpha0"] == PAPER_TABLE1["alpha0"]
    assert list(TABLE1["v_crit"]) == PAPER_TABLE1["v_crit"]  # ersa.paper types it right
    printed(table1.v_crit, figures["v_crit"], "Table 1 with the paper's gains")
    worst = max(abs(got / paper - 1) for got, paper in zip(table1.v_crit,
                                                           PAPER_TABLE1["v_crit"], strict=True))
    assert worst < 0.009
    assert list(table1.v_crit) == sorted(table1.v_crit, reverse=True)  # falls with α0


def test_free_vibration_either_side_of_the_boundary(example, table1):
    v = table1.v_crit[2]
    below = free_vibration(example, "era", v - 1.0, 0.0349)[1]
    above = free_vibration(example, "era", v + 1.0, 0.0349)[1]
    assert below.kind == "decaying" and above.unstable


def test_bare_deck_boundary_is_the_linear_critical_speed(example):
    """A linear system has one critical speed whatever the amplitude."""
    result = flutter_boundary(example, None, [0.001, 0.05], BoundarySettings(tol=0.1),
                              workers=1)
    linear, _ = independent.example_flutter_speeds()["none"]  # the flutter determinant
    for v in result.v_crit:
        assert v == pytest.approx(linear, abs=0.1)  # the bisection's tol


def test_process_pool_and_dask_give_identical_results(example):
    distributed = pytest.importorskip("distributed")
    alpha0 = [0.0175, 0.0873]
    settings = BoundarySettings(duration=150.0, tol=0.2)
    with ProcessPoolExecutor(2) as pool:
        local = flutter_boundary(example, "era", alpha0, settings, executor=pool, workers=2)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        remote = flutter_boundary(example, "era", alpha0, settings,
                                  executor=client.get_executor(), workers=2)
    assert local.v_crit == remote.v_crit
    serial = flutter_boundary(example, "era", alpha0, settings, workers=1)
    assert serial.v_crit == local.v_crit


def test_resumed_sweep_equals_an_uninterrupted_one(example, tmp_path):
    alpha0 = [0.0035, 0.0349, 0.1745]
    settings = BoundarySettings(duration=150.0, tol=0.2)
    checkpoint = tmp_path / "sweep.json"
    seen = []

    def interrupt(done, total):
        seen.append(done)
        if done >= 1:
            raise KeyboardInterrupt
    with pytest.raises(KeyboardInterrupt):
        flutter_boundary(example, "era", alpha0, settings, workers=3, checkpoint=checkpoint,
                         progress=interrupt)
    saved = json.loads(checkpoint.read_text())
    assert 1 <= len(saved["results"]) < 3
    calls = []
    resumed = flutter_boundary(example, "era", alpha0, settings, workers=1,
                               checkpoint=checkpoint, progress=lambda d, t: calls.append(d))
    assert calls[0] == len(saved["results"])  # what was saved is not computed again
    whole = flutter_boundary(example, "era", alpha0, settings, workers=1)
    assert resumed.v_crit == whole.v_crit
    with pytest.raises(ersa.ErsaError, match="belongs to another configuration"):
        flutter_boundary(example, "rmd", alpha0, settings, workers=1, checkpoint=checkpoint)


def test_preliminary_design_reproduces_the_papers_figures(example):
    era = preliminary_design(example, "era", 1624, gear=80,
                             given={"J9": 5.07e4, "J10": 0.18e4, "J11": 4039, "J12": 1.41})
    # closed forms of Section 5 (to rounding), then the paper's figures at their precision
    assert era.mass == pytest.approx(178 * HALF_SPAN, rel=1e-12)
    assert era.mean_power == pytest.approx(5.07e4 / 300 * HALF_SPAN, rel=1e-12)
    assert era.peak_power == pytest.approx(0.18e4 * HALF_SPAN, rel=1e-12)
    assert era.motor_speed_rpm == pytest.approx(1.41 * 80 * 60 / (2 * np.pi), rel=1e-12)
    assert (round(era.mass / 1e3, 2), round(era.mean_power / 1e6, 2),
            round(era.peak_power / 1e6, 1)) == (144.54, 0.14, 1.5)
    assert era.motors == 3 and era.motor_speed_rpm < 1491
    rmd = preliminary_design(example, "rmd", 1624, gear=40,
                             given={"J9": 7.21e5, "J10": 1.89e4, "J11": 10980, "J12": 3.76})
    assert rmd.mass == pytest.approx(356 * HALF_SPAN, rel=1e-12)
    assert rmd.torque == pytest.approx(10980 * HALF_SPAN, rel=1e-12)
    assert rmd.mean_power == pytest.approx(7.21e5 / 300 * HALF_SPAN, rel=1e-12)
    # the paper prints 15.7 MW, which its own J10 × L/2 = 15.35 MW does not give
    assert rmd.peak_power == pytest.approx(1.89e4 * HALF_SPAN, rel=1e-12)
    assert (round(rmd.mass / 1e3, 1), round(rmd.torque / 1e6, 2),
            round(rmd.mean_power / 1e6, 1)) == (289.1, 8.92, 2.0)
    assert rmd.motors == 16
    # without a gear, the largest the motor's speed allows at the peak rate
    free = preliminary_design(example, "rmd", 1624, given={"J9": 1, "J10": 1, "J11": 10980,
                                                          "J12": 3.76})
    assert free.gear == np.floor(1491 * 2 * np.pi / 60 / 3.76)


def test_cli_boundary_design_device_and_reproduce(tmp_path, capsys, monkeypatch):
    example = str(ersa.example_path())
    assert main(["boundary", example, "--damper", "era", "--alpha0", "0.0349", "--workers",
                 "1", "--quiet", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    # the paper's Table 1 at 0.0349 rad, 50.2 m/s, within the 0.4 m/s that Table 1 is
    # met by (tests/test_golden.py)
    assert data["alpha0"] == [0.0349] and data["v_crit"][0] == pytest.approx(50.2, abs=0.4)
    assert main(["design-device", example, "--damper", "era", "--span", "1624", "--gear",
                 "80", "--j9", "5.07e4", "--j10", "1800", "--j11", "4039", "--j12", "1.41",
                 "--json"]) == 0
    device = json.loads(capsys.readouterr().out)
    # closed form J9 / 300 s × L/2 (the paper rounds it to 0.14 MW)
    assert device["mean_power_W"] == pytest.approx(5.07e4 / 300 * 1624 / 2, rel=1e-12)
    drawn = {name: record(monkeypatch, name) for name in (
        "plot_phase_portrait", "plot_derivatives", "plot_boundary", "plot_scenario")}
    phase = tmp_path / "phase.png"
    assert main(["simulate", example, "--damper", "era", "--v", "45", "--alpha0", "0.0349",
                 "--phase-plot", str(phase), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["response"]["kind"] == "decaying"
    check_png(phase)
    figure, (run, _) = drawn["plot_phase_portrait"].one()
    deck, arms = panels(figure, 2)
    check_label(deck.get_xlabel(), r"\alpha", "rad")
    check_label(deck.get_ylabel(), r"\dot\alpha", "rad/s")
    check_line(data_lines(deck)[0], run["alpha"], run["alpha_dot"])
    assert run["alpha"][0] == 0.0349  # the portrait starts at the initial rotation
    check_label(arms.get_xlabel(), "damper coordinate", "rad")
    check_label(arms.get_ylabel(), "its rate", "rad/s")
    lines = data_lines(arms)
    assert [line.get_label() for line in lines] == ["gamma1 [rad]", "gamma2 [rad]"]
    for line, name in zip(lines, ("gamma1", "gamma2"), strict=True):
        check_line(line, run[name], run[f"{name}_dot"])
    out = tmp_path / "report"
    assert main(["reproduce", "--quick", "--out", str(out)]) == 0
    report = (out / "report.md").read_text()
    for heading in ("## 1.", "## 2.", "## 3.", "## 4.", "## 5.", "## 6."):
        assert heading in report
    assert "–" not in report.split("## 4.")[1].split("## 5.")[0]  # Table 1 filled
    results = json.loads((out / "results.json").read_text())
    assert {"rfa", "critical_speeds", "lmi", "table1", "table2", "design"} <= set(results)
    for figure in ("fig3_derivatives.png", "table1_boundary.png", "fig4_scenario.png"):
        check_png(out / figure)
    figure, (data, rfa, reference, _) = drawn["plot_derivatives"].one()
    check_derivatives_figure(figure, data, rfa, reference)
    figure, (curves, _, reference) = drawn["plot_boundary"].one()
    (ax,) = panels(figure, 1)
    check_label(ax.get_xlabel(), r"\alpha_0", "rad")
    check_label(ax.get_ylabel(), "v_{crit}", "m/s")
    lines = data_lines(ax)
    assert len(lines) == len(curves) + 1  # one per gain set, the paper's as markers
    for line, (alpha0, v) in zip(lines, curves.values(), strict=False):
        check_line(line, alpha0, [np.nan if x is None else x for x in v])
    # the markers are the paper's Table 1, typed here from the paper
    check_line(lines[-1], [0.0035, 0.0175, 0.0349, 0.0873, 0.1745],
               [53.9, 52.6, 50.2, 43.2, 41.8])
    figure, (scenario, _) = drawn["plot_scenario"].one()
    check_scenario_figure(figure, scenario)
