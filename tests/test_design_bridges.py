"""The harness of benchmarks/design_bridges.py on one small case (the full run reports,
it does not assert: ``python benchmarks/design_bridges.py``)."""

from __future__ import annotations

import dataclasses
import importlib.util
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import ersa
from ersa.flutter import critical_speed

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "design_bridges.py"


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("design_bridges", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def test_issue_bridge_and_the_baseline_on_rmd(bench, tmp_path):
    """The issue's bridge flutters bare at 70.7 m/s (issue 20); the Nelder–Mead baseline
    finds an RMD gain stable on its models up to 1.15 x the passive speed, and the flutter
    analysis of the full model (another path than the design models) confirms it."""
    path = bench.description(bench.SECTIONS[0], tmp_path)
    config = ersa.load_config(path)
    bare = critical_speed(ersa.build_model(config, None), v_range=(1.0, 200.0)).v_crit
    assert bare == pytest.approx(70.7, abs=0.05)
    rmd = config.damper("rmd")
    passive = critical_speed(ersa.build_model(config, rmd, controller=None),
                             v_range=(1.0, 200.0)).v_crit
    goal = 1.15 * max(bare, passive)
    base = bench.nelder_mead_baseline(path, "rmd", goal)
    assert base["abscissa"] < 0
    from ersa.controllers import StateFeedback

    table = base["controller"]
    gains = StateFeedback(tuple(table["measurements"]),
                          tuple(tuple(r) for r in table["gain"]))
    v = critical_speed(ersa.build_model(config, dataclasses.replace(rmd, controller=gains)),
                       v_range=(1.0, 200.0)).v_crit
    assert v is None or v >= goal


def test_report_counts_against_both_baselines(bench):
    rows = [{"pair": f"b/{k}", "goal": 1.15, "free_found": f, "free_speed": None,
             "free_box_input_ratio": 3.0, "fair_found": b, "fair_speed": None,
             "fair_box_input_ratio": 0.5, "ersa_found": e, "ersa_seconds": 2.0,
             "ersa_box_input_ratio": r}
            for k, (f, b, e, r) in enumerate([(True, True, True, 0.5),
                                              (True, True, False, 0.4),
                                              (True, False, True, 1.5),
                                              (False, False, False, None)])]
    text = bench.report(rows)
    assert "ersa found 2 of the 3 pairs the baseline that ignores the input limit found " \
           "(and 0 more); 4 pairs" in text
    assert "ersa found 1 of the 2 pairs the fair baseline (within the input limit) found " \
           "(and 1 more); 4 pairs" in text
    # the third pair's design exceeds the limit on the whole box (r = 1.5): not counted
    assert "(r <= 1, the fair baseline's rule): ersa found 1 of the 2 pairs the fair " \
           "baseline found (and 0 more)" in text


def test_box_input_ratio_is_the_free_responses_peak_over_the_limit(bench):
    """The fair baseline's input measure on a model of one damped oscillator (x'' + 0.2 x'
    + 4 x = u, α its coordinate) against a fine exponential march; the gain table as the
    benchmark writes it."""
    from scipy import linalg

    A = np.array([[0.0, 1.0], [-4.0, -0.2]])
    model = SimpleNamespace(A=A, B_u=np.array([[0.0], [1.0]]), C_meas=np.eye(2),
                            measurement_names=("alpha", "alpha_dot"), vertex=None,
                            state_names=("alpha", "alpha_dot"))
    table = {"type": "state-feedback", "measurements": ["alpha", "alpha_dot"],
             "gain": [[0.0, -0.6]]}
    step, x, best = linalg.expm((A + model.B_u @ np.array([[0.0, -0.6]])) * 1e-3), \
        np.array([0.0349, 0.0]), 0.0
    for _ in range(60000):
        best, x = max(best, abs(0.6 * x[1])), step @ x
    ratio = bench.box_input_ratio([model], table, np.array([0.01]))
    assert ratio == pytest.approx(best / 0.01, rel=5e-3)


def test_box_input_ratio_keeps_the_crests_beside_a_slow_pole(bench):
    """A slow real pole (−0.0013 1/s, as the lag pole of bluff30's fit) sets an hour's
    horizon beside a lightly damped 0.28 Hz oscillation: the ratio against a 0.01 s
    exponential march (a fixed 3000-point grid had missed the crests by 10 %)."""
    from scipy import linalg

    A = np.array([[-0.006, 1.75, 0.0], [-1.75, -0.006, 0.0], [0.0, 0.0, -0.0013]])
    names = ("alpha", "b", "c")
    model = SimpleNamespace(A=A, B_u=np.zeros((3, 1)), C_meas=np.eye(3),
                            measurement_names=names, vertex=None, state_names=names)
    K = np.array([[1.0, 0.3, 2.0]])
    table = {"type": "state-feedback", "measurements": list(names), "gain": K.tolist()}
    step, x, best = linalg.expm(A * 1e-2), np.array([0.0349, 0.0, 0.0]), 0.0
    for _ in range(60000):
        best, x = max(best, abs(float(K[0] @ x))), step @ x
    assert bench.box_input_ratio([model], table, np.array([0.01])) == \
        pytest.approx(best / 0.01, rel=1e-3)


def test_light_deck_memd_holds_its_limit_from_still_air_up(bench, tmp_path):
    """The benchmark's light deck (8 t/m, Theodorsen) with MEMD at 1.15 x its passive
    speed: the design's free response from the box |α0| ≤ 0.0349 rad keeps the mass
    within its 10 m from still air up, by an exponential march of every goal model of
    the benchmark (its tuner once held the limit at the design speeds only, and the
    still-air response reached 12.7 m), and ersa.flutter confirms the speed."""
    from scipy import linalg

    from ersa.design import DesignSettings, design_controller

    section = next(s for s in bench.SECTIONS if s.name == "light")
    path = bench.description(section, tmp_path)
    config = ersa.load_config(path)
    memd = config.damper("memd")
    passive = critical_speed(ersa.build_model(config, memd, controller=None),
                             v_range=(1.0, 200.0)).v_crit
    goal = 1.15 * passive
    result = design_controller(config, "memd", DesignSettings(target_speed=goal,
                                                               verify=False))
    table = result.controller.to_table()
    limit = bench.input_limits(path, "memd")[0]
    for m in bench.goal_models(path, "memd", goal):
        K = np.asarray(table["gain"], dtype=float)
        cols = [list(table["measurements"]).index(n) for n in m.measurement_names]
        Kx = K[:, cols] @ m.C_meas
        A = m.A + m.B_u @ Kx
        x = np.zeros(A.shape[0])
        x[m.state_names.index("alpha")] = bench.BOX_ALPHA
        step, peak = linalg.expm(A * 0.02), 0.0
        for _ in range(30000):  # 600 s: the loop's slowest decay is above 0.02 1/s
            peak, x = max(peak, float(np.abs(Kx @ x).max())), step @ x
        assert peak <= limit * (1 + 1e-3), m.label
    v = critical_speed(ersa.build_model(config, dataclasses.replace(
        memd, controller=result.controller)), v_range=(1.0, 200.0)).v_crit
    assert v is None or v >= goal
