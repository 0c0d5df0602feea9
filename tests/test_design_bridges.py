"""The harness of benchmarks/design_bridges.py on one small case (the full run reports,
it does not assert: ``python benchmarks/design_bridges.py``)."""

from __future__ import annotations

import dataclasses
import importlib.util
import sys
from pathlib import Path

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


def test_report_counts_against_the_baseline(bench):
    rows = [{"pair": f"b/{k}", "bare": 1.0, "passive": 1.0, "goal": 1.15,
             "baseline_found": b, "baseline_speed": None, "ersa_found": e,
             "ersa_seconds": 2.0} for k, (b, e) in enumerate([(True, True), (True, False),
                                                               (False, True)])]
    text = bench.report(rows)
    assert "ersa found 1 of the 2 pairs the baseline found (and 1 more); 3 pairs" in text
