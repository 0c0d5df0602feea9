"""Start-up: ``ersa flutter`` imports only what it uses (the times are in ``ersa bench``)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from sparse_tables import sparse_table

import ersa
from ersa.numerics import pchip_coefficients

HEAVY = ("control", "cvxpy", "matplotlib", "dask", "scipy.optimize", "scipy.interpolate",
         "scipy.special")


def test_numpy_pchip_is_scipys():
    from scipy.interpolate import PchipInterpolator

    rng = np.random.default_rng(3)
    for n in (2, 3, 7, 12):
        x = np.sort(rng.uniform(0.0, 10.0, n))
        y = rng.normal(size=(n, 3))
        y[:, 2] = np.sign(y[:, 2])  # flat pieces and extrema
        np.testing.assert_allclose(pchip_coefficients(x, y), PchipInterpolator(x, y, axis=0).c,
                                   rtol=1e-10, atol=1e-12)


def test_flutter_imports_nothing_heavy(tmp_path):
    """p-k and state space (with a cached fit) on a derivatives CSV, and the example."""
    csv = tmp_path / "table.csv"
    sparse_table("plate").to_csv(csv, notation="scanlan")
    s = ersa.load_config(ersa.example_path()).section
    toml = tmp_path / "deck.toml"
    toml.write_text(f"[section]\nmass = {s.mass}\ninertia = {s.inertia}\nhalf_width = "
                    f"{s.half_width}\nfrequency_vertical = {s.frequency_vertical}\n"
                    f"frequency_torsional = {s.frequency_torsional}\n"
                    '[aero]\nmodel = "derivatives"\nderivatives = "table.csv"\n')
    env = dict(os.environ, ERSA_CACHE_DIR=str(tmp_path / "cache"))
    script = ("import json, sys\nfrom ersa.cli import main\n"
              "assert main(sys.argv[1:] + ['--json']) == 0\n"
              f"print(json.dumps(sorted(m for m in {HEAVY!r} if m in sys.modules)))\n")
    runs = [[str(toml), "--method", "statespace"],  # fits once: fills the cache
            [str(toml), "--method", "statespace"], [str(toml), "--method", "pk"],
            [str(ersa.example_path()), "--damper", "none"]]
    for i, args in enumerate(runs):
        done = subprocess.run([sys.executable, "-c", script, "flutter", *args], env=env,
                              capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, done.stderr
        loaded = json.loads(done.stdout.strip().splitlines()[-1])
        if i == 0:  # the cold run fits (scipy.optimize, and cvxpy if the mass bound acts)
            continue
        assert loaded == [], f"flutter {' '.join(args)} imported {loaded}"


def test_one_command_parser_equals_the_full_one():
    """``ersa COMMAND`` builds that command's parser alone: the same options, defaults,
    types and help as the parser of every command, for every command."""
    from ersa import cli

    full = cli.build_parser()

    def described(parser):
        return [(tuple(a.option_strings), a.dest, a.nargs, a.type, a.choices, a.required,
                 str(a.default), a.help) for a in parser._actions]

    for command in sorted(cli.COMMANDS):
        assert cli.chosen_command([command, "x.toml"]) == command
        one = cli.build_parser(command)
        assert described(cli._subparser(one, command)) == \
            described(cli._subparser(full, command)), command
        assert cli._subparser(one, command).format_help() == \
            cli._subparser(full, command).format_help()
    assert cli.chosen_command(["--help"]) is None and cli.chosen_command([]) is None
    assert cli.chosen_command(["no-such-command"]) is None


def test_flutter_builds_no_other_commands_and_imports_only_its_own(tmp_path):
    """``ersa flutter`` on the example imports neither the simulation, the margins, the
    design's requirements nor numpy.random (a model build needs no random numbers)."""
    unneeded = ("ersa.sim", "ersa.margins", "ersa.design", "numpy.random", "ersa.scenarios")
    env = dict(os.environ, ERSA_CACHE_DIR=str(tmp_path / "cache"))
    script = ("import json, sys\nfrom ersa.cli import main\n"
              "assert main(sys.argv[1:]) == 0\n"
              f"print(json.dumps(sorted(m for m in {unneeded!r} if m in sys.modules)))\n")
    done = subprocess.run([sys.executable, "-c", script, "flutter", str(ersa.example_path()),
                           "--damper", "era"], env=env, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout.strip().splitlines()[-1]) == []


@pytest.mark.parametrize("name", ["ersa", "ersa.flutter", "ersa.cli"])
def test_modules_import_nothing_heavy(name):
    done = subprocess.run([sys.executable, "-c", f"import sys, {name}; print(sorted(m for m in "
                           f"{HEAVY!r} if m in sys.modules))"], capture_output=True, text=True,
                          timeout=120)
    assert done.stdout.strip() == "[]", done.stdout + done.stderr


def test_a_command_counts_its_time_from_the_process_start():
    """The age a command reports against the parent's clock around the whole process:
    never less than the time spent before the import, never more than the whole run."""
    import time

    script = ("import time; time.sleep(0.5)\n"
              "from ersa.cli import _process_seconds\nprint(_process_seconds())")
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=120, check=True)
    total = time.perf_counter() - start
    age = float(done.stdout)
    assert 0.5 <= age <= total + 0.02  # /proc's ticks are 10 ms


@pytest.mark.slow  # a quick reproduction in a new process, 15-30 s
def test_reproduce_reports_its_run_time_with_the_start_up(tmp_path):
    import time

    env = dict(os.environ, ERSA_CACHE_DIR=str(tmp_path / "cache"))
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "ersa.cli", "reproduce", "--quick", "--out",
                           str(tmp_path / "out"), "--json"], env=env, capture_output=True,
                          text=True, timeout=600)
    total = time.perf_counter() - start
    assert done.returncode == 0, done.stderr
    data = json.loads(done.stdout)
    # all but the exit (the report is written a moment before the process ends; on a
    # loaded machine the interpreter's shutdown takes seconds)
    assert total - max(2.0, 0.2 * total) <= data["wall_seconds"] <= total
    assert data["seconds"] < data["wall_seconds"]
    line = (tmp_path / "out" / "report.md").read_text().splitlines()[-1]
    assert line.startswith(f"Run time: {data['wall_seconds']:.1f} s from the start of the "
                           "command") and "start-up" in line, line
