"""Issue 19, item 3: every command that uses the RFA refuses a fit that does not reproduce
p-k, in one line, unless the description accepts it; and the uncontrolled speeds of the
commands agree with p-k on the raw derivatives.

The deck is the 28 m deck of tests/test_aero_model.py. ``[aero] lags = 2`` with lags held
to ``[1, 3]`` gives a fit that flutters about 1 % below p-k: refused by the 0.5 % rule.
Each deck is written once per module (the fit is cached per session, ERSA_CACHE_DIR).

placement is not here: it needs a span model, and a span on measured derivatives costs
about a minute of CPU for its fit (tests/test_aero_model.py, marked slow).
"""

from __future__ import annotations

import dataclasses
import json

import pytest
from test_aero_model import V_RANGE, deck_pk, deck_table, independent_flutter, write_deck

import ersa
from ersa.cli import main
from ersa.flutter import pk_critical_speed

BAD = "lags = 2\nlag_bounds = [1.0, 3.0]"

COMMANDS = {  # the cheapest run of each command
    "simulate": ["--damper", "none", "--v", "30", "--duration", "5"],
    "scenario": ["--damper", "rmd", "--duration", "5"],
    "compare": ["--duration", "5", "--tu", "0.05"],
    "boundary": ["--damper", "rmd", "--alpha0", "0.02", "--duration", "5", "--v-range", "30",
                 "70", "--tol", "5", "--workers", "1", "--quiet"],
    "design": ["--damper", "rmd", "--no-verify", "--method", "tune", "--starts", "1"],
    "verify": ["--damper", "rmd", "--alpha0", "0.02", "--duration", "5"],
    "margins": ["--damper", "rmd"],
    "robustness": ["--damper", "none", "--samples", "4"],
}


@pytest.fixture(scope="module")
def decks(tmp_path_factory):
    paths = {}
    for name, extra in (("refused", BAD), ("accepted", BAD + "\naccept_fit = true")):
        folder = tmp_path_factory.mktemp(name)
        paths[name] = write_deck(folder, extra)
    return paths


@pytest.fixture(scope="module")
def bad_record(decks):
    record = ersa.aero_model(ersa.load_config(decks["refused"]))
    assert not record.accepted  # the premise: this fit misses p-k by more than 0.5 %
    return record


@pytest.mark.parametrize("command", list(COMMANDS))
def test_every_command_refuses_an_unchecked_fit_in_one_line(decks, bad_record, command,
                                                              capsys):
    capsys.readouterr()
    assert main([command, decks["refused"], *COMMANDS[command]]) == 2
    errors = [e for e in capsys.readouterr().err.splitlines() if e.startswith("ersa: error:")]
    assert len(errors) == 1, errors
    line = errors[0]
    pk, fit = bad_record.checks["pk"]["v_crit"], bad_record.checks["fit"]["v_crit"]
    assert abs(fit - pk) > 0.005 * pk
    assert f"p-k {pk:.2f} m/s" in line and f"closest fit: {fit:.2f} m/s" in line
    assert "tried 2:" in line and "2 lags" in line and "accept_fit = true" in line
    assert decks["refused"].replace(".toml", ".csv") in line  # this file, not a cached one


@pytest.mark.parametrize("command", list(COMMANDS))
def test_every_command_runs_an_accepted_fit_and_warns(decks, bad_record, command, capsys):
    capsys.readouterr()
    assert main([command, decks["accepted"], *COMMANDS[command]]) == 0
    warned = [e for e in capsys.readouterr().err.splitlines()
              if "used because [aero] accept_fit = true" in e]
    assert len(warned) == 1 and warned[0].startswith("ersa: warning: ")
    assert decks["accepted"].replace(".toml", ".csv") in warned[0]


def test_design_verify_and_python_agree_with_pk_on_the_accepted_deck(tmp_path, capsys):
    """Design's "uncontrolled" speed and verify's on the uncontrolled damper (the RMD
    without its controller, state space on the fit) against p-k of the same structure on
    the raw derivatives; the bare deck's state-space speed (the Python API) against p-k
    and the independent determinant of tests/test_aero_model.py. (verify has no bare-deck
    figure of its own: it needs a damper.)"""
    from ersa.design.api import linear_critical_speeds
    from ersa.verification import verify_design

    path = write_deck(tmp_path)
    config = ersa.load_config(path)
    assert ersa.aero_model(config).accepted
    pk = deck_pk()
    u, _ = independent_flutter(deck_table(), (pk.v_crit, pk.frequency_hz))
    bare = ersa.critical_speed(ersa.build_model(config), V_RANGE).v_crit
    assert bare == pytest.approx(pk.v_crit, rel=0.005)
    assert bare == pytest.approx(u, rel=0.005)
    passive = dataclasses.replace(config.dampers["rmd"], controller=None)
    pk_passive = pk_critical_speed(config, passive, v_range=V_RANGE).v_crit
    speeds = linear_critical_speeds(config, passive)
    assert speeds["statespace"] == pytest.approx(pk_passive, rel=0.005)
    assert speeds["pk"] == pytest.approx(pk_passive, rel=1e-9)
    check = verify_design(config, passive, alpha0=[0.02], duration=5.0)
    assert check.v_crit_statespace == pytest.approx(pk_passive, rel=0.005)
    assert check.v_crit_pk == pytest.approx(pk_passive, rel=1e-9)
    capsys.readouterr()
    # loose requirements: this asks for the uncontrolled speed, not a demanding design
    assert main(["design", path, *COMMANDS["design"], "--min-damping", "0.005",
                 "--decay-rate", "0", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["critical_speed"]["passive"] == pytest.approx(pk_passive, rel=0.005)
