"""A corpus of bad inputs: each gets one clear line, never a traceback.

A bad file is tested once, where it is read: the loader (:func:`ersa.load_config`, the
controller, derivative and checkpoint readers) is called directly and its one-line error
must name the file, the key or row, and the problem. Then each command is run once with one
bad file, to show that its handler reports that loader's error as it is. Command lines run
``ersa.cli.main(argv)`` in this process with stdout and stderr captured (signals, pipes,
file-size limits and file descriptors that need a real process run as subprocesses) and
check:

* no traceback, and the expected exit code (2 for bad input, 1 for an internal error);
* exactly one ``ersa: error: ...`` line, naming the file, key or option at fault;
* with ``--json``, stdout is one JSON object or nothing;
* no half-written file, no ``.tmp`` file, no clobbered input or output;
* no hang (each case is stopped after a timeout).
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import re
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest

import ersa
from ersa import cli
from ersa.io import toml_dumps

EXAMPLE = ersa.example_path()
DERIVATIVES = Path(str(EXAMPLE)).parent / "great_belt_derivatives.csv"
TIMEOUT = 60


class _Timeout(Exception):
    pass


def _alarm(signum, frame):
    raise _Timeout("the case did not finish in time (a hang)")


def run(argv: list[str]) -> tuple[int, str, str]:
    """``ersa argv`` in this process: exit code, stdout, stderr."""
    out, err = io.StringIO(), io.StringIO()
    previous = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(TIMEOUT)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = cli.main([str(a) for a in argv])
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    return code, out.getvalue(), err.getvalue()


def check_refused(argv: list, expected: tuple[str, ...], code: int = 2,
                  files: Path | None = None) -> str:
    """Run a bad case and check the common promises; returns stderr."""
    before = _snapshot(files) if files is not None else None
    status, out, err = run(argv)
    assert "Traceback" not in err and "Traceback" not in out, err
    assert status == code, f"exit {status} (expected {code}); stderr: {err}"
    errors = [line for line in err.splitlines() if line.startswith("ersa: error:")]
    assert len(errors) == 1, err
    assert not [line for line in err.splitlines() if line.startswith("  File ")], err
    for text in expected:
        assert text in errors[0], f"{text!r} not in {errors[0]!r}"
    if "--json" in argv and out.strip():
        json.loads(out)
    elif "--json" in argv:
        assert out == ""
    if files is not None:
        assert _snapshot(files) == before, "an input or output file changed"
        assert not list(files.rglob("*.tmp")), "a temporary file was left behind"
    return err


def _snapshot(folder: Path) -> dict[str, tuple[int, int]]:
    """Size and modification time of every file (a rewrite changes the time)."""
    return {str(p): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in sorted(folder.rglob("*")) if p.is_file()}


# --------------------------------------------------------------------------- the corpus
def _example() -> dict:
    return tomllib.loads(Path(EXAMPLE).read_text())


def _one_damper(table: dict | None = None) -> dict:
    """The example with one damper, ``rmd`` (every command can select it)."""
    data = _example()
    data["dampers"] = {"rmd": table if table is not None else data["dampers"]["rmd"]}
    return data


def _with(path: tuple[str, ...], value) -> dict:
    data = _one_damper()
    node = data
    for key in path[:-1]:
        node = node[key]
    if value is None:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return data


def _renamed(section: str, old: str, new: str) -> dict:
    data = _one_damper()
    data[section][new] = data[section].pop(old)
    return data


PLUGIN_SOURCES = {
    "syntax.py": "def broken(:\n",
    "exits.py": "import sys\nsys.exit(3)\n",
    "raises.py": "raise RuntimeError('plugin failed on import')\n",
    "prints.py": "print('hello from the plugin')\nclass NotADamper:\n    pass\n",
    "interrupts.py": "raise ImportError('a missing dependency')\n",
}

# name -> (description as a dict, or raw bytes; expected words of the error)
CONFIGS: dict[str, tuple[object, tuple[str, ...]]] = {
    "non_utf8": (b"[section]\nmass = 1.0 # \xff\xfe\n", ("not UTF-8", "line 2")),
    "binary": (b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR", ("not UTF-8",)),
    "invalid_toml": (b"[section\nmass = \n", ("not valid TOML",)),
    "nested_arrays": (b"x = " + b"[" * 50000 + b"]" * 50000 + b"\n", ("not valid TOML",)),
    "huge_integer": (b"[section]\nmass = 1" + b"0" * 6000 + b"\n", ("not valid TOML",)),
    "nul_byte": (b"[section]\nmass = \"\x00\"\n", ("not valid TOML",)),
    "empty": (b"", ("section: table is missing",)),
    "misspelt_inertia": (_renamed("section", "inertia", "inertai"),
                         ("section.inertai: unknown key", "did you mean inertia?")),
    "misspelt_mass": (_renamed("section", "mass", "mas"),
                      ("section.mas: unknown key", "did you mean mass?")),
    "misspelt_density": (_renamed("air", "density", "densty"),
                         ("air.densty: unknown key", "did you mean density?")),
    "missing_inertia": (_with(("section", "inertia"), None), ("section.inertia: is missing",)),
    "negative_mass": (_with(("section", "mass"), -1.0), ("section.mass", "positive")),
    "string_mass": (_with(("section", "mass"), "heavy"), ("section.mass", "number")),
    "nan_mass": (_with(("section", "mass"), float("nan")), ("section.mass", "finite")),
    "inf_inertia": (_with(("section", "inertia"), float("inf")), ("section.inertia",
                                                                  "finite")),
    "zero_frequency": (_with(("section", "frequency_torsional"), 0.0),
                       ("section.frequency_torsional", "positive")),
    "impossible_unbalance": (_with(("section", "static_unbalance"), 2.0e5),
                             ("section.static_unbalance", "mass x inertia")),
    "equal_unbalance": (_with(("section", "static_unbalance"), (17800.0 * 2.1e6) ** 0.5),
                        ("section.static_unbalance",)),
    "unknown_top_key": (dict(_one_damper(), sectoin={"mass": 1.0}),
                        ("sectoin: unknown key", "did you mean section?")),
    "aero_shape": (_with(("aero", "A0"), [1.0, 2.0]), ("aero.A0", "shape 2x2")),
    "aero_model": (_with(("aero", "model"), "magic"), ("aero.model", "one of")),
    "aero_bool_entry": (_with(("aero", "R"), [True, 0.5]), ("aero.R", "number")),
    "damper_type_typo": (_one_damper({"type": "rmdd", "mass": 356.0, "radius": 4.0}),
                         ("dampers.rmd.type", "did you mean rmd?")),
    "damper_misspelt_key": (_one_damper({"type": "rmd", "mas": 356.0, "radius": 4.0}),
                            ("dampers.rmd.mas: unknown key", "did you mean mass?")),
    "controller_wrong_kind": (_one_damper({"type": "rmd", "mass": 356.0, "radius": 4.0,
                                           "controller": {"type": "pd", "proportional": 1.0,
                                                          "derivative": 1.0}}),
                              ("dampers.rmd.controller.type",)),
    "controller_misspelt": (_one_damper({"type": "rmd", "mass": 356.0, "radius": 4.0,
                                         "controller": {"type": "rate", "gian": 130.0}}),
                            ("controller.gian: unknown key", "did you mean gain?")),
    "none_damper": (dict(_example(), dampers={"none": {"type": "rmd", "mass": 1.0,
                                                       "radius": 1.0}}), ("reserved",)),
    "plugin_this": (_one_damper({"type": "this:s"}), ("dampers.rmd.type", "'this' is not a "
                                                      "declared plugin", "[plugins]")),
    "plugin_os_system": (_one_damper({"type": "os:system"}), ("'os' is not a declared",)),
    "plugin_no_module": (_one_damper({"type": ":Thing"}), ("dampers.rmd.type", "PLUGIN:Class")),
    "plugin_no_class": (_one_damper({"type": "this:"}), ("dampers.rmd.type", "PLUGIN:Class")),
    "plugin_declared_not_damper": (dict(_one_damper({"type": "os:system"}),
                                        plugins={"os": "os"}),
                                   ("dampers.rmd.type", "not a dataclass deriving from Damper")),
    "plugin_declared_no_attr": (dict(_one_damper({"type": "os:NoSuchThing"}),
                                     plugins={"os": "os"}), ("has no 'NoSuchThing'",)),
    "plugin_missing_module": (dict(_one_damper({"type": "nope:Thing"}),
                                   plugins={"nope": "no_such_module_anywhere"}),
                              ("plugins.nope", "ModuleNotFoundError")),
    "plugin_missing_file": (dict(_one_damper({"type": "amd:Thing"}),
                                 plugins={"amd": "missing_plugin.py"}),
                            ("plugins.amd", "does not exist")),
    "plugin_bad_name": (dict(_one_damper(), plugins={"not-a-name": "x.py"}),
                        ("plugins.not-a-name", "identifier")),
    "plugin_bad_value": (dict(_one_damper(), plugins={"x": "rm -rf /"}), ("plugins.x",)),
    "controller_plugin_undeclared": (_one_damper({"type": "rmd", "mass": 356.0, "radius": 4.0,
                                                  "controller": {"type": "os:system"}}),
                                     ("dampers.rmd.controller.type", "not a declared")),
    **{f"plugin_{name[:-3]}": (dict(_one_damper({"type": "p:Thing"}), plugins={"p": name}),
                               ("plugins.p", "importing")) for name in PLUGIN_SOURCES
       if name != "prints.py"},
    "plugin_prints": (dict(_one_damper({"type": "p:NotADamper"}),
                           plugins={"p": "prints.py"}), ("not a dataclass deriving",)),
    "derivatives_non_utf8": (dict(_one_damper(), aero={"model": "derivatives",
                                                       "derivatives": "bad.csv"}),
                             ("bad.csv", "row 1")),  # read as cp1252 (spreadsheets' files)
    "derivatives_folder": (dict(_one_damper(), aero={"model": "derivatives",
                                                     "derivatives": "folder"}),
                           ("derivatives",)),
}

SPECIAL = {"missing": None, "folder": None, "dev_zero": None, "fifo": None, "huge": None}

def _span(structure: dict | None = None, modes: dict | None = None, aero: dict | None = None
          ) -> dict:
    """The shipped span example (its mode-shape file by absolute path) with changes."""
    data = tomllib.loads(Path(ersa.example_path("great_belt_span.toml")).read_text())
    data.pop("dampers", None)
    data["structure"]["mode_shapes"] = str(ersa.example_path("great_belt_span_modes.csv"))
    data["structure"].update(structure or {})
    for name, table in (modes or {}).items():
        data["structure"]["modes"][name] = table
    if aero is not None:
        data["aero"] = aero
    return data


_DERIVATIVES_CSV = str(ersa.example_path("great_belt_derivatives.csv"))
# issue 21: modal input as FE programs give it, derivative tables as published
CONFIGS.update({
    "modal_mass_negative": (_span(modes={"VS1": {"frequency": 0.1, "modal_mass": -1.0}}),
                            ("structure.modes.VS1.modal_mass", "positive")),
    "modal_mass_text": (_span(modes={"VS1": {"frequency": 0.1, "modal_mass": "heavy"}}),
                        ("structure.modes.VS1.modal_mass", "number")),
    "modal_stiffness_alone": (_span(modes={"TS1": {"modal_stiffness": 1e6}}),
                              ("structure.modes.TS1.modal_stiffness", "needs modal_mass")),
    "modal_frequency_disagrees": (_span(modes={"TS1": {"frequency": 0.3, "modal_mass": 1e6,
                                                       "modal_stiffness": 1e6}}),
                                  ("structure.modes.TS1.frequency", "disagrees")),
    "modal_no_frequency": (_span(modes={"TS1": {"modal_mass": 1e6}}),
                           ("structure.modes.TS1.frequency", "is missing")),
    "mass_normalised_and_modal_mass": (_span({"mass_normalised": True},
                                             {"VS1": {"frequency": 0.1, "modal_mass": 2.0}}),
                                       ("structure.modes.VS1.modal_mass", "mass-normalised")),
    "modal_mode_typo": (_span(modes={"VS1": {"frequency": 0.1, "modal_mas": 2.0}}),
                        ("structure.modes.VS1.modal_mas: unknown key",
                         "did you mean modal_mass?")),
    "lateral_mass_zero": (_span({"lateral_mass": 0.0}), ("structure.lateral_mass",
                                                          "positive")),
    "conventions_bad": (_span({"conventions": {"h": "sideways"}}),
                        ("structure.conventions.h", "one of", "down, up")),
    "conventions_typo": (_span({"conventions": {"alpha_units": "deg"}}),
                         ("structure.conventions.alpha_units: unknown key",)),
    "modal_file_and_shapes": (_span({"modal_file": "modes.json"}),
                              ("structure.mode_shapes", "not both")),
    "modal_file_missing": (dict(_span(), structure={"model": "modal", "span": 1624.0,
                                                    "modal_file": "no_such_modes.json"}),
                           ("structure.modal_file", "does not exist")),
    "extrapolation_unknown_derivative": (_span(aero={
        "model": "derivatives", "derivatives": _DERIVATIVES_CSV,
        "extrapolation": {"default": "hold", "H9": "hold"}}),
        ("aero.extrapolation.H9", "unknown derivative")),
    "extrapolation_bad_policy": (_span(aero={
        "model": "derivatives", "derivatives": _DERIVATIVES_CSV,
        "extrapolation": {"h4": "freeze"}}), ("aero.extrapolation.h4", "one of")),
    "extrapolation_bad_notation": (_span(aero={
        "model": "derivatives", "derivatives": _DERIVATIVES_CSV,
        "extrapolation": {"notation": "zasso"}}), ("aero.extrapolation.notation", "polimi")),
    "derivatives_list_missing": (_span(aero={
        "model": "derivatives", "derivatives": [_DERIVATIVES_CSV, "no_such_table.csv"]}),
        ("aero.derivatives[1]", "does not exist")),
    "derivatives_list_numbers": (_span(aero={"model": "derivatives", "derivatives": [1, 2]}),
                                 ("aero.derivatives", "list of them")),
    "derivatives_twice": (_span(aero={"model": "derivatives",
                                      "derivatives": [_DERIVATIVES_CSV, _DERIVATIVES_CSV]}),
                          ("great_belt_derivatives.csv", "also given by")),
})



@pytest.fixture(scope="module")
def corpus(tmp_path_factory) -> Path:
    """A folder of bad files (and good ones to combine them with)."""
    root = tmp_path_factory.mktemp("corpus")
    for name, (content, _) in CONFIGS.items():
        data = content if isinstance(content, bytes) else toml_dumps(content).encode()
        (root / f"{name}.toml").write_bytes(data)
    for name, source in PLUGIN_SOURCES.items():
        (root / name).write_text(source)
    (root / "bad.csv").write_bytes(b"k,chh_re\n0.1,\xff\n")
    (root / "folder").mkdir()
    (root / "folder.toml").mkdir()
    os.mkfifo(root / "fifo.toml")
    with open(root / "huge.toml", "wb") as handle:  # sparse: 17 MiB of nothing on disk
        handle.truncate(17 * 2**20)
    (root / "good.toml").write_text(toml_dumps(_one_damper()))
    (root / "a_file").write_text("not a folder\n")
    return root


def _config_path(corpus: Path, name: str) -> str:
    if name == "dev_zero":
        return "/dev/zero"
    return str(corpus / f"{name}.toml")


SPECIAL_EXPECTED = {"missing": ("missing.toml", "does not exist"),
                    "folder": ("folder.toml", "not a regular file (a folder)"),
                    "dev_zero": ("/dev/zero", "not a regular file"),
                    "fifo": ("fifo.toml", "not a regular file"),
                    "huge": ("huge.toml", "MB, the limit of an input file")}

@contextlib.contextmanager
def _deadline(seconds: int = TIMEOUT):
    """Stop a case that hangs (a FIFO opened for reading blocks forever)."""
    previous = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def _refusal(load, *args) -> str:
    """The one-line message of the ErsaError that ``load(*args)`` raises."""
    with _deadline(), pytest.raises(ersa.ErsaError) as info:
        load(*args)
    text = str(info.value)
    assert "\n" not in text and text.strip() == text, text
    return text


def load_description(path) -> None:
    """What every command does with its description: load it and build its damper (which
    imports a declared plugin)."""
    ersa.load_config(path).damper()


@pytest.mark.parametrize("name", [*SPECIAL, *CONFIGS])
def test_loader_refuses_bad_description(corpus, name):
    path = _config_path(corpus, name)
    expected = SPECIAL_EXPECTED.get(name) or CONFIGS[name][1]
    if name not in SPECIAL and not name.startswith("derivatives"):  # else the CSV is named
        expected = (Path(path).name, *expected)
    text = _refusal(load_description, path)
    for words in expected:
        assert words in text, f"{words!r} not in {text!r}"


def _commands_with(dest: str) -> list[str]:
    """The commands with an option (or argument) ``dest``, read from the parser."""
    parser = cli.build_parser()
    return sorted(c for c in cli.COMMANDS if any(
        a.dest == dest for a in cli._subparser(parser, c)._actions))


COMMAND_ARGS = {  # what a command line needs besides CONFIG (short runs)
    "simulate": ["--duration", "1"],
    "calibrate": ["--critical-speed", "39.1", "--damper", "rmd"],
    "scenario": ["--duration", "2"],
    "compare": ["--duration", "2"],
    "design-lmi": ["--no-boundary"],
    "boundary": ["--duration", "2", "--workers", "1"],
    "design-device": ["--span", "100", "--j9", "1", "--j10", "1", "--j11", "1", "--j12", "1"],
    "verify": ["--duration", "2"],
    "placement": ["--positions", "100"],
    "design": ["--no-verify"],
    "bound": ["--horizon", "2", "--interval", "0.5", "--alpha0", "0.1"],
}


def test_every_command_with_a_description_is_covered():
    assert len(_commands_with("config")) >= 13
    assert set(COMMAND_ARGS) <= set(_commands_with("config"))


@pytest.mark.parametrize("command", _commands_with("config"))
def test_command_reports_the_loaders_error(corpus, command):
    """One bad description through each command: its one line is the loader's message."""
    path = _config_path(corpus, "misspelt_inertia")
    message = _refusal(load_description, path)
    err = check_refused([command, path, *COMMAND_ARGS.get(command, []), "--json"], (),
                        files=corpus)
    assert [line for line in err.splitlines() if line.startswith("ersa:")] == [
        f"ersa: error: {message}"]


@pytest.mark.parametrize(("options", "words"), [
    (["--horizon", "3", "--interval", "0.7"], ("--horizon / --interval", "whole number")),
    (["--max-input", "1", "2", "3"], ("--max-input", "got 3")),
    (["--max-input", "-5"], ("--max-input", "positive")),
    (["--energy-weight", "-1"], ("--energy-weight", ">= 0")),
    (["--alpha0", "0"], ("--alpha0", "non-zero")),
    (["--damper", "none"], ("good.toml", "needs a damper")),
])
def test_bound_refuses_bad_options(corpus, options, words):
    """ersa bound: each bad option is one line naming it, before any optimisation."""
    check_refused(["bound", corpus / "good.toml", *options, "--json"], words, files=corpus)


def test_fit_rfa_reports_the_section_loaders_error(corpus):
    path = _config_path(corpus, "misspelt_inertia")
    message = _refusal(ersa.load_config, path)
    err = check_refused(["fit-rfa", DERIVATIVES, "--section", path, "--json"], (),
                        files=corpus)
    assert [line for line in err.splitlines() if line.startswith("ersa:")] == [
        f"ersa: error: {message}"]


def test_a_special_file_through_a_command_does_not_block(corpus):
    check_refused(["flutter", _config_path(corpus, "fifo"), "--json"],
                  SPECIAL_EXPECTED["fifo"], files=corpus)
    check_refused(["simulate", "/dev/zero", "--json"], SPECIAL_EXPECTED["dev_zero"])


def test_plugin_output_stays_off_stdout(tmp_path, capfd):
    """``print`` and ``os.write(1, ...)`` of a plugin, at import and when ersa calls it,
    reach stderr: with --json, stdout is the JSON alone (checked at the file descriptor)."""
    (tmp_path / "chatty.py").write_text(
        "import os\nprint('hello from the import')\nos.write(1, b'fd 1 at import\\n')\n"
        "from dataclasses import dataclass\nfrom typing import ClassVar\nimport casadi as ca\n"
        "import ersa\n\n@dataclass(frozen=True)\nclass Spring(ersa.Damper):\n"
        "    mass: float = ersa.param(unit='kg/m', check='positive')\n"
        "    stiffness: float = ersa.param(unit='N/m^2', check='positive')\n"
        "    name: str = 'tmd'\n    controller: object = None\n"
        "    coordinates: ClassVar[tuple[str, ...]] = ('z',)\n\n"
        "    @property\n    def total_mass(self):\n        return self.mass\n\n"
        "    def kinetic_energy(self, q, section):\n"
        "        print('called'); os.write(1, b'fd 1 in a call\\n')\n"
        "        return 0.5 * self.mass * q.rate('z') ** 2\n\n"
        "    def potential_energy(self, q, inputs, section):\n"
        "        return 0.5 * self.stiffness * (q['z'] - q['h']) ** 2\n\n"
        "    def power(self, q, inputs, motion, section):\n"
        "        return {'control': ca.SX(0)}\n")
    data = _example()
    data["plugins"] = {"tmd": "chatty.py"}
    data["dampers"] = {"tmd": {"type": "tmd:Spring", "mass": 356.0, "stiffness": 140.5}}
    (tmp_path / "chatty.toml").write_text(toml_dumps(data))
    code = cli.main(["flutter", str(tmp_path / "chatty.toml"), "--json"])
    out, err = capfd.readouterr()
    assert code == 0, err
    assert json.loads(out)["v_crit"] > 0  # the whole of stdout is one JSON object
    for line in ("hello from the import", "fd 1 at import", "called", "fd 1 in a call"):
        assert line in err
    print("after")  # stdout is ersa's again once the command ended
    assert capfd.readouterr().out == "after\n"


def test_unselected_plugin_is_not_imported(corpus, tmp_path):
    data = _example()
    data["plugins"] = {"p": str(corpus / "exits.py")}
    data["dampers"]["custom"] = {"type": "p:Thing"}
    path = tmp_path / "two.toml"
    path.write_text(toml_dumps(data))
    config = ersa.load_config(path)
    assert config.damper("rmd").name == "rmd"  # the plugin's sys.exit never ran
    with pytest.raises(ersa.ConfigError, match="SystemExit"):
        config.damper("custom")


def test_declared_plugin_damper_runs(tmp_path):
    """A ``.py`` file declared in [plugins], relative to the description, is a damper."""
    (tmp_path / "mass_on_spring.py").write_text(
        "from dataclasses import dataclass\nfrom typing import ClassVar\nimport casadi as ca\n"
        "import ersa\n\n@dataclass(frozen=True)\nclass Spring(ersa.Damper):\n"
        "    mass: float = ersa.param(unit='kg/m', check='positive')\n"
        "    stiffness: float = ersa.param(unit='N/m^2', check='positive')\n"
        "    name: str = 'tmd'\n    controller: object = None\n"
        "    coordinates: ClassVar[tuple[str, ...]] = ('z',)\n\n"
        "    @property\n    def total_mass(self):\n        return self.mass\n\n"
        "    def kinetic_energy(self, q, section):\n"
        "        return 0.5 * self.mass * q.rate('z') ** 2\n\n"
        "    def potential_energy(self, q, inputs, section):\n"
        "        return 0.5 * self.stiffness * (q['z'] - q['h']) ** 2\n\n"
        "    def power(self, q, inputs, motion, section):\n"
        "        return {'control': ca.SX(0)}\n")
    data = _example()
    data["plugins"] = {"tmd": "mass_on_spring.py"}
    data["dampers"] = {"tmd": {"type": "tmd:Spring", "mass": 356.0, "stiffness": 140.5}}
    (tmp_path / "tmd.toml").write_text(toml_dumps(data))
    code, out, err = run(["flutter", tmp_path / "tmd.toml", "--json"])
    assert code == 0, err
    bare = ersa.flutter.critical_speed(ersa.build_model(ersa.load_config(EXAMPLE), None))
    # a passive mass on a spring tuned near f_h moves v_crit, but not by more than 20 %
    v_crit = json.loads(out)["v_crit"]
    assert v_crit != pytest.approx(bare.v_crit, abs=1e-3)
    assert abs(v_crit / bare.v_crit - 1) < 0.2


# --------------------------------------------------------------------------- controllers
CONTROLLERS = {
    "missing": (None, ("missing.toml", "does not exist")),
    "folder": (None, ("folder.toml", "not a regular file")),
    "dev_zero": (None, ("/dev/zero", "not a regular file")),
    "fifo": (None, ("fifo.toml", "not a regular file")),
    "non_utf8": (b"[controller]\ntype = \"rate\" # \xc3\x28\n", ("not UTF-8",)),
    "invalid": (b"[controller\n", ("not valid TOML",)),
    "no_table": (b"[gains]\nK1 = [1, 2]\n", ("controller: table is missing",)),
    "wrong_kind": (b"[controller]\ntype = \"gain-scheduled\"\nK1 = [1.0, 2.0, 3.0, 4.0]\n"
                   b"K2 = [1.0, 2.0, 3.0, 4.0]\n", ("controller",)),
    "misspelt": (b"[controller]\ntype = \"rate\"\ngian = 130.0\n",
                 ("controller.gian: unknown key", "did you mean gain?")),
    "undeclared_plugin": (b"[controller]\ntype = \"os:system\"\n", ("not a declared plugin",)),
    "nan_gain": (b"[controller]\ntype = \"rate\"\ngain = nan\n", ("controller.gain", "finite")),
}


def _controller_path(corpus: Path, name: str) -> Path:
    content, _ = CONTROLLERS[name]
    if content is None:
        return Path(_config_path(corpus, name))
    path = corpus / f"ctl_{name}.toml"
    if not path.exists():
        path.write_bytes(content)
    return path


def load_controller_for(description, path) -> None:
    """What a command does with ``--controller``: read the file and put its controller on
    the description's damper (a controller of another kind is refused there)."""
    from ersa.models.system import replace_controller

    damper = ersa.load_config(description).damper()
    replace_controller(damper, ersa.load_controller(path), str(path))


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_loader_refuses_bad_controller_file(corpus, name):
    text = _refusal(load_controller_for, corpus / "good.toml", _controller_path(corpus, name))
    for words in CONTROLLERS[name][1]:
        assert words in text, f"{words!r} not in {text!r}"


@pytest.mark.parametrize("command", _commands_with("controller"))
def test_command_reports_the_controller_loaders_error(corpus, command):
    path = _controller_path(corpus, "misspelt")
    message = _refusal(load_controller_for, corpus / "good.toml", path)
    err = check_refused([command, corpus / "good.toml", "--controller", path,
                         *COMMAND_ARGS.get(command, []), "--json"], (), files=corpus)
    assert [line for line in err.splitlines() if line.startswith("ersa:")] == [
        f"ersa: error: {message}"]


# --------------------------------------------------------------------------- derivatives
HEADER = "k,chh_re,chh_im,cha_re,cha_im,cah_re,cah_im,caa_re,caa_im\n"
ROW = "0.{i},1,0.1,1,0.1,1,0.1,1,0.1\n"
DERIVATIVE_FILES = {
    "non_utf8": (HEADER.encode() + b"0.1,1,0.1,\xff,0.1,1,0.1,1,0.1\n", ("row 2",
                                                                         "cha_re")),
    "empty": (b"", ("no header",)),
    "bad_header": (b"k,a,b\n0.1,1,2\n", ("row 1", "header")),
    "text_cell": ((HEADER + "0.1,1,0.1,one,0.1,1,0.1,1,0.1\n").encode(), ("cha_re",)),
    "nan_cell": ((HEADER + "0.1,1,0.1,nan,0.1,1,0.1,1,0.1\n").encode(), ("finite",)),
    "short_row": ((HEADER + "0.1,1,0.1\n").encode(), ("row 2", "expected 9")),
    "negative_k": ((HEADER + "".join(ROW.format(i=i) for i in range(1, 9))
                    + "-1,1,0.1,1,0.1,1,0.1,1,0.1\n").encode(), ("row 10",)),
    "too_few_rows": ((HEADER + ROW.format(i=1)).encode(), ("at least",)),
    "too_many_rows": ((HEADER + "".join(f"{0.001 * (i + 1):.6f},1,0.1,1,0.1,1,0.1,1,0.1\n"
                                        for i in range(20000))).encode(), ("rows", "limit")),
}


# issue 21: empty cells (not measured there) are read; a column or row without any value is not
DERIVATIVE_FILES.update({
    "empty_column": (b"V*,H1,A2\n2,-1,\n4,-2,\n6,-3,\n8,-4,\n10,-5,\n",
                     ("row 1, column A2", "every cell empty")),
    "empty_row": (b"V*,H1,A2\n2,-1,0.1\n4,,\n6,-3,0.2\n", ("row 3", "no derivative value")),
    "empty_abscissa": (b"V*,H1,A2\n2,-1,0.1\n,-2,0.1\n", ("row 3, column V*", "finite")),
})


def _derivative_path(corpus: Path, name: str) -> Path:
    if name not in DERIVATIVE_FILES:
        return Path(_config_path(corpus, name))
    path = corpus / f"deriv_{name}.csv"
    if not path.exists():
        path.write_bytes(DERIVATIVE_FILES[name][0])
    return path


def _read_for_a_fit(path) -> None:
    """What ``fit-rfa`` reads: the table, with the rows its default fit needs."""
    from ersa.rfa import read_derivatives
    from ersa.rfa.derivatives import unknowns_per_element

    read_derivatives(path, unknowns_per_element("minimum-state", 2))


@pytest.mark.parametrize("name", [*sorted(set(DERIVATIVE_FILES) - {"too_many_rows"}),
                                  *SPECIAL])
def test_loader_refuses_bad_derivative_file(corpus, name):
    path = _derivative_path(corpus, name)
    expected = DERIVATIVE_FILES[name][1] if name in DERIVATIVE_FILES else SPECIAL_EXPECTED[name]
    text = _refusal(_read_for_a_fit, path)
    assert path.name in text
    for words in expected:
        assert words in text, f"{words!r} not in {text!r}"


def test_fit_refuses_a_table_past_its_limit(corpus):
    """A table the reader takes, but too long for a fit: the fit's one line."""
    check_refused(["fit-rfa", _derivative_path(corpus, "too_many_rows"), "--json"],
                  DERIVATIVE_FILES["too_many_rows"][1], files=corpus)


@pytest.mark.parametrize("json_flag", [[], ["--json"]])
def test_fit_rfa_reports_the_derivative_loaders_error(corpus, tmp_path, json_flag):
    path = _derivative_path(corpus, "short_row")
    message = _refusal(_read_for_a_fit, path)
    err = check_refused(["fit-rfa", path, "--out", tmp_path / "rfa.toml", *json_flag], (),
                        files=corpus)
    assert [line for line in err.splitlines() if line.startswith("ersa:")] == [
        f"ersa: error: {message}"]
    assert not (tmp_path / "rfa.toml").exists()


# --------------------------------------------------------------------------- option values
OPTIONS = [  # (command line after CONFIG, words of the error)
    ("simulate", ["--duration", "1e9"], ("--duration", "steps")),
    ("simulate", ["--dt", "1e-9"], ("--dt", "steps")),
    ("simulate", ["--duration", "-1"], ("--duration", "positive")),
    ("simulate", ["--duration", "inf"], ("--duration",)),
    ("simulate", ["--duration", "nan"], ("--duration",)),
    ("simulate", ["--dt", "0"], ("--dt", "positive")),
    ("simulate", ["--dt", "nan"], ("--dt",)),
    ("simulate", ["--dt", "10", "--duration", "1"], ("--dt",)),
    ("simulate", ["--v", "-5"], ("--v",)),
    ("simulate", ["--v", "nan"], ("--v",)),
    ("simulate", ["--v", "inf"], ("--v",)),
    ("simulate", ["--alpha0", "nan"], ("--alpha0",)),
    ("simulate", ["--alpha0", "inf"], ("--alpha0",)),
    ("simulate", ["--integrator", "euler"], ("--integrator", "invalid choice")),
    ("simulate", ["--v", "fast"], ("--v", "invalid float")),
    ("simulate", ["--damper", "nope"], ("dampers", "no damper 'nope'")),
    ("flutter", ["--v-range", "1", "1e9"], ("--v-range", "--v-step", "points")),
    ("flutter", ["--v-step", "1e-9"], ("--v-step", "points")),
    ("flutter", ["--v-range", "10", "1"], ("--v-range",)),
    ("flutter", ["--v-range", "0", "10"], ("--v-range",)),
    ("flutter", ["--v-range", "-5", "10"], ("--v-range",)),
    ("flutter", ["--v-range", "1", "inf"], ("--v-range",)),
    ("flutter", ["--v-range", "nan", "10"], ("--v-range",)),
    ("flutter", ["--v-step", "0"], ("--v-step",)),
    ("flutter", ["--v-step", "-1"], ("--v-step",)),
    ("flutter", ["--v-step", "nan"], ("--v-step",)),
    ("flutter", ["--method", "pk", "--v-range", "1", "1e9"], ("--v-range", "points")),
    ("flutter", ["--method", "pk", "--v-step", "0"], ("--v-step",)),
    ("flutter", ["--gamma", "nan"], ("--gamma",)),
    ("flutter", ["--method", "magic"], ("--method", "invalid choice")),
    ("calibrate", ["--critical-speed", "-1"], ("--critical-speed", "positive")),
    ("calibrate", ["--critical-speed", "0"], ("--critical-speed", "positive")),
    ("calibrate", ["--critical-speed", "nan"], ("--critical-speed",)),
    ("calibrate", ["--critical-speed", "inf"], ("--critical-speed",)),
    ("calibrate", ["--critical-speed", "1e-308"], ("--critical-speed", "1 m/s")),
    ("calibrate", ["--critical-speed", "1e6"], ("--critical-speed", "limit")),
    ("calibrate", ["--critical-speed", "39", "--parameter", "colour"], ("colour",)),
    ("scenario", ["--duration", "1e9"], ("--duration",)),
    ("scenario", ["--dt", "1e-9"], ("--dt",)),
    ("scenario", ["--tu", "-1"], ("--tu",)),
    ("scenario", ["--tu", "nan"], ("--tu",)),
    ("scenario", ["--v", "-1"], ("--v",)),
    ("scenario", ["--seed", "-1"], ("--seed",)),
    ("scenario", ["--f-max", "-1"], ("--f-max",)),
    ("scenario", ["--spectrum", "gale"], ("--spectrum", "invalid choice")),
    ("compare", ["--tu", "-1"], ("--tu",)),
    ("compare", ["--tu", *["0.05"] * 101], ("--tu", "100")),
    ("compare", ["--tu", "nan"], ("--tu",)),
    ("compare", ["--duration", "1e9"], ("--duration",)),
    ("compare", ["--dt", "0"], ("--dt",)),
    ("design-lmi", ["--decay", "-1"], ("--decay",)),
    ("design-lmi", ["--umax", "0"], ("--umax",)),
    ("design-lmi", ["--radius", "-1"], ("--radius",)),
    ("design-lmi", ["--gain-weight", "-1"], ("--gain-weight",)),
    ("design-lmi", ["--decay", "nan"], ("--decay",)),
    ("design-lmi", ["--design-speed", "-1"], ("--design-speed",)),
    ("design-lmi", ["--design-speed", "1e308"], ("--design-speed",)),
    ("design-lmi", ["--umax", "1e308"], ("--umax",)),
    ("design-lmi", ["--decay", "1e308"], ("--decay",)),
    ("design", ["--budget", "0", "--damper", "era"], ("energy_budget",)),
    ("design", ["--evaluations", "0", "--damper", "era"], ("evaluations",)),
    ("design", ["--start", "best"], ("--start",)),
    ("boundary", ["--tol", "0"], ("--tol",)),
    ("boundary", ["--tol", "nan"], ("--tol",)),
    ("boundary", ["--tol", "1e-308"], ("--tol", "resolution")),
    ("boundary", ["--workers", "0"], ("--workers",)),
    ("boundary", ["--v-range", "70", "30"], ("--v-range",)),
    ("boundary", ["--duration", "1e9"], ("--duration",)),
    ("boundary", ["--dt", "1e-9"], ("--dt",)),
    ("boundary", ["--alpha0", "nan"], ("--alpha0",)),
    ("boundary", ["--alpha0", *["0.01"] * 2000], ("--alpha0",)),
    ("design-device", ["--span", "1e308"], ("--span",)),
    ("design-device", ["--span", "-1"], ("--span",)),
    ("design-device", ["--span", "0"], ("--span",)),
    ("design-device", ["--span", "nan"], ("--span",)),
    ("design-device", ["--motor-torque", "0"], ("torque",)),
    ("design-device", ["--motor-speed", "-1"], ("speed",)),
    ("design-device", ["--gear", "-1"], ("--gear",)),
    ("design-device", ["--j9", "nan"], ("--j9",)),
    ("design-device", ["--j10", "-1"], ("--j10",)),
    ("design-device", ["--j9", "1", "--j10", "1", "--j11", "1", "--j12", "1e-308"], ("--j12",)),
    ("design-device", ["--motor-speed", "inf"], ("--motor-speed",)),
    ("design-device", ["--j9", "1", "--j10", "1", "--j12", "1e308", "--j11", "1e308"],
     ("finite",)),
    ("verify", ["--duration", "1e9"], ("--duration",)),
    ("verify", ["--tu", "-1"], ("--tu",)),
    ("verify", ["--alpha0", "nan"], ("--alpha0",)),
]


@pytest.mark.parametrize(("command", "rest", "expected"), OPTIONS,
                         ids=[f"{c}{''.join(r[:2])}" for c, r, _ in OPTIONS])
def test_bad_option_value(corpus, command, rest, expected):
    check_refused([*_argv(command, corpus, rest), "--json"], expected)


def test_bad_option_value_without_json_is_the_same_line(corpus):
    lines = [check_refused([*_argv("simulate", corpus, ["--dt", "0"]), *flag], ("--dt",))
             for flag in ([], ["--json"])]
    assert lines[0] == lines[1]


WIND = [
    (["--duration", "1e9"], ("--duration", "samples")),
    (["--dt", "1e-9"], ("--dt", "samples")),
    (["--duration", "-1"], ("--duration",)),
    (["--dt", "0"], ("--dt",)),
    (["--v", "0"], ("--v",)),
    (["--v", "nan"], ("--v",)),
    (["--tu", "-0.1"], ("--tu",)),
    (["--seed", "-1"], ("--seed",)),
    (["--f-max", "nan"], ("--f-max",)),
    (["--f-max", "0"], ("--f-max",)),
]


@pytest.mark.parametrize(("rest", "expected"), WIND, ids=["".join(r) for r, _ in WIND])
def test_bad_wind_option(tmp_path, rest, expected):
    out = tmp_path / "wind.csv"
    out.write_text("kept\n")
    check_refused(["wind", "--out", out, *rest, "--json"], expected, files=tmp_path)
    assert out.read_text() == "kept\n"


FIT_OPTIONS = [
    (["--lags", "0"], ("--lags",)),
    (["--lags", "100"], ("at least",)),  # more unknowns than the data's rows
    (["--starts", "0"], ("--starts",)),
    (["--starts", "-3"], ("--starts",)),
    (["--starts", "1000000"], ("--starts", "100")),
    (["--lag-values", "-1", "0.5"], ("lag",)),
    (["--lag-values", "nan"], ("lag",)),
    (["--steady-state", "1", "2", "3", "nan"], ("--steady-state",)),
    (["--theodorsen"], ("DATA.csv", "--theodorsen")),
]


@pytest.mark.parametrize(("rest", "expected"), FIT_OPTIONS,
                         ids=["".join(r[:2]) for r, _ in FIT_OPTIONS])
def test_bad_fit_option(rest, expected):
    check_refused(["fit-rfa", DERIVATIVES, *rest, "--json"], expected)


def test_required_option_is_one_line():
    check_refused(["calibrate", EXAMPLE, "--json"], ("--critical-speed", "required"))
    # --span is optional for span models, so the section's need is the library's one line
    check_refused(["design-device", EXAMPLE, "--damper", "era"], ("--span", "section model"))
    check_refused(["wind"], ("--out", "required"))
    check_refused([], ("COMMAND", "required"))
    check_refused(["no-such-command"], ("invalid choice",))


def test_fit_rfa_needs_data():
    check_refused(["fit-rfa", "--json"], ("DATA.csv", "--theodorsen"))


def test_fit_rfa_refuses_unknown_options():
    from ersa.rfa import fit_rfa, read_derivatives

    data = read_derivatives(DERIVATIVES)
    with pytest.raises(ersa.InputError, match="bogus_option"):
        fit_rfa(data, 2, "roger", bogus_option=1)
    with pytest.raises(ersa.InputError, match="bogus_option"):
        fit_rfa(data, 2, "minimum-state", bogus_option=1)
    with pytest.raises(ersa.InputError, match="starts"):
        fit_rfa(data, 2, "minimum-state", starts=0)


# --------------------------------------------------------------------------- outputs
def _output_options() -> list[tuple[str, str]]:
    """Every (command, option) that names a file the command writes, from the parser."""
    parser = cli.build_parser()
    return sorted((c, a.option_strings[0]) for c in cli.COMMANDS
                  for a in cli._subparser(parser, c)._actions
                  if a.dest in cli.OUTPUTS and a.option_strings and c != "reproduce")


def test_every_file_option_is_an_input_or_an_output():
    """A new option naming a file must be declared one or the other (cli.INPUTS, OUTPUTS),
    so that the check of outputs against inputs sees it."""
    parser = cli.build_parser()
    for command in cli.COMMANDS:
        for action in cli._subparser(parser, command)._actions:
            metavar = action.metavar if isinstance(action.metavar, str) else ""
            if "." in metavar or action.dest in ("config", "data"):
                assert action.dest in cli.OUTPUTS or action.dest in cli.INPUTS, \
                    (command, action.dest)
    assert len(_output_options()) >= 16


def _argv(command: str, corpus: Path, rest: list[str]) -> list:
    argv = [command, corpus / "good.toml", *COMMAND_ARGS.get(command, [])]
    if command == "design-device" and any(r.startswith("--j") for r in rest):
        argv = [command, corpus / "good.toml", "--span", "100"]
    if command in ("design-lmi", "design"):
        argv[1] = EXAMPLE  # an ERA
    if command == "fit-rfa":
        argv = [command, DERIVATIVES]
    if command == "wind":
        argv = [command]
    return [*argv, *rest]


@pytest.mark.parametrize(("command", "option"), _output_options())
def test_every_output_goes_through_the_check(corpus, tmp_path, command, option):
    """Each output option is refused on an input of its command, before any work; where
    the command reads no file, on a folder."""
    argv = _argv(command, corpus, [])
    inputs = [a for a in argv[1:2] if isinstance(a, Path)]
    if command == "wind" or not inputs:
        target, words = corpus / "folder", ("is a folder",)
    else:
        target = tmp_path / inputs[0].name  # a copy, so that an overwrite would show
        target.write_bytes(inputs[0].read_bytes())
        argv[1], words = target, (f"{option} {target} is the", "choose another name")
    check_refused([*argv, option, target, "--json"], words, files=tmp_path)


OUTPUT_PLACES = {"folder": ("folder", "is a folder"), "under_a_file": ("a_file/x.out", "cannot"),
                 "device": ("/dev/null", "not a regular file"),
                 "fifo": ("fifo.toml", "not a regular file"),
                 "the_input": ("good.toml", "is the description")}


@pytest.mark.parametrize("where", sorted(OUTPUT_PLACES))
def test_unwritable_output(corpus, where):
    """Outputs that cannot be written, or must not be: refused before any work."""
    name, problem = OUTPUT_PLACES[where]
    target = corpus / name
    check_refused(["simulate", corpus / "good.toml", "--duration", "1", "--out", target,
                   "--json"], (str(target), problem), files=corpus)
    assert Path("/dev/null").is_char_device()


@pytest.fixture
def described(tmp_path) -> Path:
    """A folder with descriptions that name other files: a span model's mode shapes, a
    derivative table, a plugin, and a controller file."""
    examples = Path(ersa.__file__).parents[1] / "examples"
    for name in ("great_belt_span.toml", "great_belt_span_modes.csv",
                 "active_mass_damper.toml", "active_mass_damper.py",
                 "era_tuned_controller.toml"):
        (tmp_path / name).write_bytes((examples / name).read_bytes())
    (tmp_path / "d.csv").write_bytes(DERIVATIVES.read_bytes())
    data = _one_damper()
    data["aero"] = {"model": "derivatives", "derivatives": "d.csv"}
    (tmp_path / "dm.toml").write_text(toml_dumps(data))
    data["aero"]["derivatives"] = str(tmp_path / "d.csv")
    (tmp_path / "absolute.toml").write_text(toml_dumps(data))
    (tmp_path / "law.py").write_text("class Law:\n    pass\n")
    (tmp_path / "law.toml").write_text('[plugins]\nlaw = "law.py"\n\n[controller]\n'
                                       'type = "law:Law"\n')
    return tmp_path


OVERWRITES = {  # (command line in the folder, the words of the one line)
    "mode_shapes": (["simulate", "great_belt_span.toml", "--damper", "none", "--duration", "5",
                     "--out", "great_belt_span_modes.csv"],
                    ("--out great_belt_span_modes.csv is the mode-shape file of "
                     "great_belt_span.toml; choose another name",)),
    "derivatives": (["flutter", "dm.toml", "--method", "pk", "--plot", "d.csv"],
                    ("--plot d.csv is the derivative file of dm.toml",)),
    "plugin": (["design", "active_mass_damper.toml", "--damper", "amd", "--no-verify", "--out",
                "active_mass_damper.py"],
               ("--out active_mass_damper.py is the plugin 'amd' of active_mass_damper.toml",)),
    "section": (["fit-rfa", "d.csv", "--section", "dm.toml", "--out", "dm.toml"],
                ("--out dm.toml is the description of --section",)),
    "data": (["fit-rfa", "d.csv", "--out", "d.csv"], ("--out d.csv is the derivative file",)),
    "description": (["verify", "dm.toml", "--out", "dm.toml"],
                    ("--out dm.toml is the description",)),
    "controller": (["simulate", "great_belt_span.toml", "--controller",
                    "era_tuned_controller.toml", "--phase-plot", "era_tuned_controller.toml"],
                   ("--phase-plot era_tuned_controller.toml is the controller file",)),
    "checkpoint_over_description": (["boundary", "dm.toml", "--checkpoint", "dm.toml"],
                                    ("--checkpoint dm.toml is the description",)),
    "two_outputs": (["compare", "dm.toml", "--out", "t.md", "--csv", "t.md"],
                    ("--csv t.md is also the output of --out",)),
    "two_outputs_by_path": (["boundary", "dm.toml", "--plot", "c.json", "--checkpoint",
                             "./x/../c.json"], ("also the output of --plot",)),
    "absolute_reference": (["flutter", "absolute.toml", "--plot", "d.csv"],
                           ("--plot d.csv is the derivative file of absolute.toml",)),
    "controller_plugin": (["flutter", "dm.toml", "--controller", "law.toml", "--plot",
                           "law.py"], ("--plot law.py is the plugin 'law' of law.toml",)),
    "hard_link": (["flutter", "dm.toml", "--plot", "hard.csv"],
                  ("--plot hard.csv is the derivative file of dm.toml", "d.csv")),
    "symbolic_link": (["simulate", "great_belt_span.toml", "--out", "soft.csv"],
                      ("--out soft.csv is the mode-shape file", "great_belt_span_modes.csv")),
}


@pytest.mark.parametrize("case", sorted(OVERWRITES))
def test_outputs_never_overwrite_inputs(described, monkeypatch, case):
    """Every file a command reads (the description, every file it names, a controller or
    data file), and every other output of the command, is protected: one line naming both
    roles, exit 2, before any work, and every file as it was."""
    monkeypatch.chdir(described)
    (described / "x").mkdir()
    os.link(described / "d.csv", described / "hard.csv")
    os.symlink("great_belt_span_modes.csv", described / "soft.csv")
    argv, words = OVERWRITES[case]
    check_refused([*argv, "--json"], words, files=described)


def test_fit_and_wind_and_reproduce_outputs(corpus, tmp_path):
    check_refused(["fit-rfa", "--theodorsen", "--out", corpus / "folder"], ("is a folder",))
    check_refused(["fit-rfa", DERIVATIVES, "--plot", "/dev/null"], ("not a regular file",))
    check_refused(["wind", "--out", corpus / "a_file" / "w.csv"], ("a_file",))
    check_refused(["reproduce", "--out", corpus / "a_file", "--quick"], ("a_file",))


# --------------------------------------------------------------------------- checkpoints
def _checkpoint_key(config_path: Path) -> str:
    from ersa.boundary import BoundarySettings, _checkpoint_key

    config = ersa.load_config(config_path)
    return _checkpoint_key(config, "rmd", BoundarySettings(duration=2.0))


CHECKPOINTS = {
    "list": lambda key: "[]",
    "results_string": lambda key: json.dumps({"key": key, "results": "oops"}),
    "speed_string": lambda key: json.dumps({"key": key, "results": [[0.0035, "fast", 3]]}),
    "alpha_string": lambda key: json.dumps({"key": key, "results": [["a", 42.6, 3]]}),
    "short_entry": lambda key: json.dumps({"key": key, "results": [[0.0035, 42.6]]}),
    "count_float": lambda key: json.dumps({"key": key, "results": [[0.0035, 42.6, 2.5]]}),
    "negative_speed": lambda key: json.dumps({"key": key, "results": [[0.0035, -4.0, 3]]}),
    "nan_speed": lambda key: json.dumps({"key": key, "results": [[0.0035, float("nan"), 3]]}),
    "no_results": lambda key: json.dumps({"key": key}),
    "other_key": lambda key: json.dumps({"key": "0" * 64, "results": []}),
    "invalid_json": lambda key: "{\"key\": ",
    "nested_json": lambda key: "[" * 100000 + "]" * 100000,
    "huge_integer": lambda key: json.dumps({"key": key}).replace("}", ", \"r\": 1" + "0" * 6000
                                                               + "}"),
    "non_utf8": lambda key: b"{\"key\": \"\xff\"}",
}


def _checkpoint_path(corpus: Path, tmp_path: Path, name: str) -> Path:
    if name not in CHECKPOINTS:
        return Path(_config_path(corpus, name))
    path = tmp_path / "checkpoint.json"
    content = CHECKPOINTS[name](_checkpoint_key(corpus / "good.toml"))
    path.write_bytes(content if isinstance(content, bytes) else content.encode())
    return path


@pytest.mark.parametrize("name", [*sorted(CHECKPOINTS), "folder", "dev_zero", "fifo"])
def test_loader_refuses_bad_checkpoint(corpus, tmp_path, name):
    from ersa.boundary import read_checkpoint

    path = _checkpoint_path(corpus, tmp_path, name)
    assert path.name in _refusal(read_checkpoint, path, _checkpoint_key(corpus / "good.toml"))


def test_boundary_reports_the_checkpoint_loaders_error(corpus, tmp_path):
    from ersa.boundary import read_checkpoint

    path = _checkpoint_path(corpus, tmp_path, "speed_string")
    message = _refusal(read_checkpoint, path, _checkpoint_key(corpus / "good.toml"))
    err = check_refused(["boundary", corpus / "good.toml", *COMMAND_ARGS["boundary"],
                         "--checkpoint", path, "--json"], (), files=tmp_path)
    assert [line for line in err.splitlines() if line.startswith("ersa:")] == [
        f"ersa: error: {message}"]


# --------------------------------------------------------------------------- noise
def test_critical_speed_option_is_named():
    err = check_refused(["calibrate", EXAMPLE, "--critical-speed", "-1"], ())
    assert "--critical-speed" in err and "-0.05" not in err


def test_cvodes_blow_up_is_one_result_not_thousands_of_warnings(capfd):
    code = cli.main(["simulate", str(EXAMPLE), "--damper", "rmd", "--v", "1e4", "--integrator",
                     "cvodes", "--duration", "2", "--json"])
    out, err = capfd.readouterr()
    assert code == 0 and json.loads(out)["diverged"] is True
    assert len(err.splitlines()) == 1, err[:2000]  # the progress line only


def test_infeasible_lmi_names_the_options(capfd):
    """The ersa line names the option; whatever a solver warns is not this test's business
    (its text changes between releases), but no traceback or source line may show."""
    code = cli.main(["design-lmi", str(EXAMPLE), "--damper", "era", "--decay", "100", "--json"])
    out, err = capfd.readouterr()
    errors = [line for line in err.splitlines() if line.startswith("ersa: error:")]
    assert code == 2 and out == "" and len(errors) == 1, err
    assert errors[0].startswith("ersa: error: --decay: LMI synthesis infeasible"), errors[0]
    assert "Traceback" not in err and not [line for line in err.splitlines()
                                           if line.startswith("  File ")], err


def test_internal_errors_exit_1_and_debug_shows_the_traceback(monkeypatch):
    def broken(args):
        raise ZeroDivisionError("a bug")
    monkeypatch.setitem(cli.COMMANDS, "bench", broken)
    check_refused(["bench", "--quick"], ("internal error", "ZeroDivisionError", "ERSA_DEBUG"),
                  code=1)
    monkeypatch.setenv("ERSA_DEBUG", "1")
    _, _, err = run(["bench", "--quick"])
    assert "Traceback" in err and "ZeroDivisionError: a bug" in err


def test_library_warnings_are_one_line(monkeypatch):
    import warnings

    def noisy(args):
        warnings.warn("Solution may be inaccurate.\n  Try another solver", UserWarning,
                      stacklevel=2)
        return 0
    monkeypatch.setitem(cli.COMMANDS, "bench", noisy)
    code, _, err = run(["bench"])
    assert code == 0
    assert err == "ersa: warning: Solution may be inaccurate. Try another solver\n"


def test_cli_defaults_come_from_the_settings():
    from ersa.boundary import BoundarySettings
    from ersa.lmi.synthesis import LMISettings
    from ersa.sim.integrators import SimulationSettings

    parser = cli.build_parser()
    boundary = cli.parse_args(parser, ["boundary", "c.toml"])
    assert (boundary.tol, boundary.duration, boundary.dt, tuple(boundary.v_range)) == (
        BoundarySettings().tol, BoundarySettings().duration, BoundarySettings().dt,
        BoundarySettings().v_range)
    lmi = cli.parse_args(parser, ["design-lmi", "c.toml"])
    assert (lmi.decay, lmi.umax, lmi.radius) == (LMISettings().decay_rate, LMISettings().u_max,
                                                 LMISettings().radius)
    assert cli.parse_args(parser, ["simulate", "c.toml"]).dt == SimulationSettings().dt
    for command in cli.COMMANDS:  # the shared parent gives every command --json
        assert any(a.dest == "json" for a in cli._subparser(parser, command)._actions)
        help_text = cli._subparser(parser, command).format_help()  # every default renders
        assert "_Lazy" not in help_text and "%(" not in help_text


def test_cli_reads_only_the_chosen_commands_defaults(monkeypatch):
    """Defaults are read lazily: parsing `flutter` reads the flutter sweep's defaults and
    no other command's (so it imports neither the LMI, the fitting nor the scenarios)."""
    read = []
    resolve = cli._Lazy.resolve

    def spy(self):
        read.append(self.owner)
        return resolve(self)
    monkeypatch.setattr(cli._Lazy, "resolve", spy)
    parser = cli.build_parser()
    assert read == []
    args = cli.parse_args(parser, ["flutter", "c.toml"])
    assert set(read) == {cli._FLUTTER} and list(args.v_range) == [1.0, 100.0]


def test_nan_in_results_json_is_null():
    import numpy as np

    from ersa.io import json_dumps

    text = json_dumps({"v": float("nan"), "w": np.array([1.0, np.inf]), "n": np.float64(-np.inf)})
    assert json.loads(text) == {"v": None, "w": [1.0, None], "n": None}


# --------------------------------------------------------------------------- JIT cache
def test_damaged_jit_cache_entry_is_rebuilt(tmp_path, monkeypatch):
    """A truncated, foreign or empty cache entry is rebuilt, in this process and in a
    later one (the entry is replaced, never rewritten in place: it may be mapped)."""
    from ersa.sim import compiled

    if not compiled.jit_enabled():
        pytest.skip("no C compiler")
    import casadi as ca

    monkeypatch.setenv("ERSA_CACHE_DIR", str(tmp_path))
    x = ca.SX.sym("x", 2)
    function = ca.Function("harden_probe", [x], [ca.vertcat(2 * x[0], x[0] * x[1])])
    compiled.compile_function(function)
    (library,) = (tmp_path / "jit").glob("harden_probe_*.so")
    whole = library.read_bytes()
    assert compiled._intact(library)
    wrong_class = whole[:4] + bytes([1]) + whole[5:]  # "wrong ELF class"
    for damage in (wrong_class, whole[: len(whole) // 2], b"", b"\x7fELF\x02", b"#!/bin/sh\n"):
        spare = tmp_path / "damaged"
        spare.write_bytes(damage)
        os.replace(spare, library)
        assert not compiled._intact(library)
        compiled._LOADED.clear()
        native = compiled.compile_function(function)
        assert native(np.array([3.0, 4.0]))[0].ravel().tolist() == [6.0, 12.0]
        assert compiled._intact(library)
    spare.write_bytes(wrong_class)
    os.replace(spare, library)
    code = ("import casadi as ca, numpy as np\nfrom ersa.sim import compiled\n"
            "x = ca.SX.sym('x', 2)\n"
            "f = ca.Function('harden_probe', [x], [ca.vertcat(2 * x[0], x[0] * x[1])])\n"
            "print(compiled.compile_function(f)(np.array([3.0, 4.0]))[0].ravel().tolist())\n")
    env = dict(os.environ, PYTHONPATH=str(Path(ersa.__file__).parents[1]),
               ERSA_CACHE_DIR=str(tmp_path))
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                          timeout=TIMEOUT, check=False)
    assert done.returncode == 0 and done.stdout.strip() == "[6.0, 12.0]", done.stderr
    assert not [p for p in (tmp_path / "jit").iterdir() if not p.name.endswith(".so")]


# --------------------------------------------------------------------------- processes
def _spawn(argv: list, **kwargs) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(Path(ersa.__file__).parents[1]))
    return subprocess.Popen([sys.executable, "-m", "ersa.cli", *map(str, argv)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env,
                            start_new_session=True, **kwargs)


def _children(pid: int) -> list[int]:
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                found.append(int(entry.name))
    return found


def _wait_for(predicate, timeout: float = 30.0, poll: float = 0.05) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(poll)
    return False


def _boundary(tmp_path: Path, workers: int) -> tuple[subprocess.Popen, Path]:
    checkpoint = tmp_path / "boundary.json"
    alpha0 = ["0.0035", "0.0349", "0.0873", "0.1745"]
    process = _spawn(["boundary", EXAMPLE, "--damper", "rmd", "--duration", "6000", "--alpha0",
                      *alpha0, "--workers", str(workers), "--checkpoint", checkpoint,
                      "--quiet", "--json"])
    return process, checkpoint


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_signal_stops_boundary_workers(tmp_path, signum):
    """SIGTERM or SIGINT to the main process alone: workers end, exit 143/130, one line."""
    process, checkpoint = _boundary(tmp_path, workers=2)
    try:
        assert _wait_for(lambda: len(_children(process.pid)) >= 2), "no workers started"
        workers = _children(process.pid)
        time.sleep(0.5)
        process.send_signal(signum)
        out, err = process.communicate(timeout=TIMEOUT)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
    err = err.decode()
    assert process.returncode == (143 if signum == signal.SIGTERM else 130), err
    assert "Traceback" not in err and out == b""
    assert len([line for line in err.splitlines() if line.startswith("ersa:")]) == 1, err
    assert _wait_for(lambda: not any(Path(f"/proc/{w}").exists() for w in workers), 10), \
        "orphaned workers"
    assert not list(tmp_path.glob("*.tmp"))


@pytest.mark.slow
def test_ctrl_c_to_the_group_keeps_finished_work(tmp_path):
    """Ctrl-C reaches every process of the group; finished amplitudes stay checkpointed."""
    process, checkpoint = _boundary(tmp_path, workers=2)
    try:
        assert _wait_for(checkpoint.exists, 120), "no amplitude finished"
        os.killpg(process.pid, signal.SIGINT)
        _, err = process.communicate(timeout=TIMEOUT)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
    assert process.returncode == 130 and b"Traceback" not in err, err
    saved = json.loads(checkpoint.read_text())
    assert saved["results"] and all(isinstance(v, float) for _, v, _ in saved["results"])


def test_sigterm_during_wind_leaves_no_temporary_file(tmp_path):
    """SIGTERM while the record is being written: no hidden .tmp file stays behind."""
    out = tmp_path / "wind.csv"
    process = _spawn(["wind", "--duration", "3000", "--dt", "0.01", "--out", out])
    try:
        writing = _wait_for(lambda: any(p.suffix == ".tmp" for p in tmp_path.iterdir()),
                            TIMEOUT, 0.0005)
        process.send_signal(signal.SIGTERM)
        _, err = process.communicate(timeout=TIMEOUT)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
    assert process.returncode == (143 if writing else 0), err
    assert b"Traceback" not in err
    assert [p.name for p in tmp_path.iterdir()] in ([], ["wind.csv"])


@pytest.mark.slow  # the in-process cases already refuse every FIFO without opening it
def test_fifo_description_does_not_block(corpus):
    process = _spawn(["flutter", corpus / "fifo.toml"])
    _, err = process.communicate(timeout=TIMEOUT)
    assert process.returncode == 2 and b"not a regular file" in err


def test_broken_pipe_is_quiet():
    process = _spawn(["fit-rfa", DERIVATIVES, "--method", "roger", "--lag-values", "0.2",
                      "0.6", "--json"])
    process.stdout.close()  # the reader went away, like `| head -c 0`
    err = process.stderr.read().decode()
    process.wait(timeout=TIMEOUT)
    assert process.returncode == 0, err
    assert "Traceback" not in err and "error" not in err, err


# --------------------------------------------------------------------------- full disks, caches
_LIMITED = """import resource, sys
limit = int(sys.argv[1])
resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))  # a disk that is full at `limit`
from ersa.cli import main
sys.exit(main(sys.argv[2:]))
"""


def _limited(tmp_path: Path, limit: int, argv: list, stdout=subprocess.DEVNULL):
    """``ersa argv`` in a process that cannot write files beyond ``limit`` bytes (stderr is
    a pipe, which the limit does not touch)."""
    env = dict(os.environ, PYTHONPATH=str(Path(ersa.__file__).parents[1]),
               ERSA_CACHE_DIR=str(tmp_path / "cache"))
    return subprocess.run([sys.executable, "-c", _LIMITED, str(limit), *map(str, argv)],
                          stdout=stdout, stderr=subprocess.PIPE, text=True, env=env,
                          cwd=tmp_path, timeout=TIMEOUT, check=False)


def _one_error(err: str) -> str:
    assert "Traceback" not in err, err
    errors = [line for line in err.splitlines() if line.startswith("ersa: error:")]
    assert len(errors) == 1, err
    return errors[0]


def test_a_full_disk_names_the_file(tmp_path):
    """A write that fails (here: a file-size limit, as a full disk) names the file, keeps
    what was there, and leaves no temporary file; a fresh JIT cache that cannot be written
    (the compiler's output is cut as well) only costs time."""
    (tmp_path / "run.csv").write_text("kept\n")
    done = _limited(tmp_path, 4000, ["simulate", EXAMPLE, "--damper", "rmd", "--duration", "20",
                                     "--out", "run.csv"])
    line = _one_error(done.stderr)
    assert done.returncode == 2 and "run.csv" in line and "File too large" in line, line
    assert (tmp_path / "run.csv").read_text() == "kept\n"
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
    assert "simulate" not in line and "internal" not in line


def test_a_full_disk_on_stdout_is_named(tmp_path):
    with open(tmp_path / "out.json", "w") as handle:
        done = _limited(tmp_path, 100, ["flutter", EXAMPLE, "--damper", "rmd", "--json"],
                        stdout=handle)
    line = _one_error(done.stderr)
    assert done.returncode == 2 and "standard output" in line and "File too large" in line


@pytest.fixture
def derivative_description(tmp_path) -> Path:
    (tmp_path / "d.csv").write_bytes(DERIVATIVES.read_bytes())
    data = _one_damper()
    data["aero"] = {"model": "derivatives", "derivatives": "d.csv"}
    (tmp_path / "dm.toml").write_text(toml_dumps(data))
    return tmp_path / "dm.toml"


def _results_with_cache(monkeypatch, cache: Path, description: Path) -> dict:
    """flutter on a derivative table (the RFA cache) and simulate (the JIT cache) with the
    cache at ``cache``, each from a fresh process's caches in memory."""
    from ersa.flutter import aeromodel
    from ersa.models import aerodata, system
    from ersa.sim import compiled

    monkeypatch.setenv("ERSA_CACHE_DIR", str(cache))
    results = {}
    for argv, key in ((["flutter", description, "--damper", "rmd"], "v_crit"),
                      (["simulate", EXAMPLE, "--damper", "rmd", "--duration", "1"], "max_abs")):
        monkeypatch.setattr(aerodata, "_MEMORY", {})
        monkeypatch.setattr(aeromodel, "_MEMORY", {})
        monkeypatch.setattr(compiled, "_LOADED", {})
        monkeypatch.setattr(system, "_MODELS", {})  # the models with their compiled steps
        monkeypatch.setattr(ersa.io, "_WARNED_ONCE", set())
        code, out, err = run([*argv, "--json"])
        assert code == 0 and "ersa: error" not in err and "Traceback" not in err, err
        # a warning at most per cache (the RFA, the checked aerodynamic model, the JIT),
        # paths left out: the test's own folder is named after "cache"
        said = [re.sub(r"/\S+", "", line) for line in err.splitlines()]
        assert len([line for line in said if "cache" in line]) <= 3, err
        results[argv[0]] = json.loads(out)[key]
    return results


@pytest.mark.parametrize("damage", ["cache_is_a_file", "cache_unwritable", "entry_is_a_folder"])
def test_cache_problems_only_cost_time(tmp_path, monkeypatch, derivative_description, damage):
    """The RFA cache (flutter on a derivative table) and the JIT cache (simulate): a cache
    folder that is a file, that cannot be created, or entries that are folders give the
    same results as a good cache, with a warning at most."""
    good = tmp_path / "good_cache"
    expected = _results_with_cache(monkeypatch, good, derivative_description)
    cache = {"cache_is_a_file": tmp_path / "a_file", "entry_is_a_folder": tmp_path / "copy",
             "cache_unwritable": Path("/proc/ersa-cache")}[damage]  # not even root writes there
    if damage == "cache_is_a_file":
        cache.write_text("not a folder\n")
    if damage == "entry_is_a_folder":
        entries = [e.relative_to(good) for e in good.rglob("*") if e.is_file()]
        # the fitted RFA (rfa/) and the checked aerodynamic model (aeromodel/)
        assert any(e.parts[0] in ("rfa", "aeromodel") for e in entries)
        for entry in entries:
            (cache / entry).mkdir(parents=True)  # a folder where the file would be
    assert _results_with_cache(monkeypatch, cache, derivative_description) == expected


# --------------------------------------------------------------------------- odd inputs
def test_mode_shapes_with_a_byte_order_mark(tmp_path):
    """A mode-shape CSV saved by a spreadsheet with a UTF-8 BOM reads as without one."""
    source = Path(ersa.example_path("great_belt_span.toml"))
    modes = source.with_name("great_belt_span_modes.csv")
    (tmp_path / "great_belt_span.toml").write_bytes(source.read_bytes())
    (tmp_path / "great_belt_span_modes.csv").write_bytes(b"\xef\xbb\xbf" + modes.read_bytes())
    with_bom = ersa.load_config(tmp_path / "great_belt_span.toml").structure
    plain = ersa.load_config(source).structure
    assert [m.name for m in with_bom.modes] == [m.name for m in plain.modes]
    assert np.array_equal(with_bom.x, plain.x)


def _float_options() -> list[tuple[str, str, int]]:
    """Every (command, option, number of values) that takes numbers, from the parser."""
    parser = cli.build_parser()
    found = []
    for command in sorted(cli.COMMANDS):
        for action in cli._subparser(parser, command)._actions:
            if action.type is cli._finite_float and action.option_strings:
                count = action.nargs if isinstance(action.nargs, int) else 1
                found.append((command, action.option_strings[0], count))
    return found


def test_every_number_option_refuses_nan_and_infinity(corpus, monkeypatch):
    """nan, inf and -inf are refused by every number option (``simulate --stations nan``
    wrote NaN columns), in one line naming the option, before any work."""
    options = _float_options()
    parser = cli.build_parser()
    monkeypatch.setattr(cli, "build_parser", lambda command=None: parser)  # one for 300 lines
    assert len(options) > 60 and ("simulate", "--stations", 1) in options
    for command, option, count in options:
        for value in ("nan", "inf", "-inf", "NaN"):
            given = [f"{option}={value}"] if count == 1 else [option, *[value] * count]
            if value.startswith("-") and count > 1:
                continue  # argparse reads "-inf" after an option of several values as a flag
            argv = [*_argv(command, corpus, []), *given]
            status, out, err = run(argv)
            line = _one_error(err)
            assert status == 2 and out == "", (argv, err)
            assert f"argument {option}" in line and "finite" in line, line


def test_simulate_stations_nan_is_refused(corpus):
    check_refused(["simulate", corpus / "good.toml", "--stations", "nan", "--json"],
                  ("--stations", "finite", "nan"))


def test_stale_temporary_files_are_removed_on_the_next_write(tmp_path):
    """A write killed mid-way (SIGKILL) leaves its temporary file; the next write of the
    same output removes it, and leaves a live writer's and other outputs' alone."""
    from ersa.io import atomic_write_text, temporary_name

    out = tmp_path / "table.csv"
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)
    stale = out.with_name(f".table.csv.{dead.stdout.strip()}.0a1b2c3d.tmp")
    earlier = out.with_name(".table.csv.k2j4_x9q.tmp")  # mkstemp's names, of older versions
    live = temporary_name(out)  # this process's: a concurrent write
    other = tmp_path / f".table.csv.5.{os.getpid()}.0a1b2c3d.tmp"  # of "table.csv.5"
    for path in (stale, earlier, live, other):
        path.write_text("partial")
    atomic_write_text(out, "x\n")
    assert out.read_text() == "x\n"
    assert not stale.exists() and not earlier.exists()
    assert live.exists() and other.exists()


def test_sigkill_during_a_write_leaves_nothing_that_lasts(tmp_path):
    """A process SIGKILLed between writing its temporary file and the rename leaves the
    output as it was; the next run of a command writing that output leaves no temporary
    file behind."""
    out = tmp_path / "wind.csv"
    out.write_text("before\n")
    code = ("import os, signal, sys\nfrom ersa import io\n"
            "os.replace = lambda *a: os.kill(os.getpid(), signal.SIGKILL)\n"
            "io.atomic_write_text(sys.argv[1], 'partial')\n")
    env = dict(os.environ, PYTHONPATH=str(Path(ersa.__file__).parents[1]))
    killed = subprocess.run([sys.executable, "-c", code, str(out)], env=env, check=False,
                            timeout=TIMEOUT)
    assert killed.returncode == -signal.SIGKILL
    assert out.read_text() == "before\n" and len(list(tmp_path.glob(".wind.csv.*.tmp"))) == 1
    check = _spawn(["wind", "--duration", "10", "--out", out])
    _, err = check.communicate(timeout=TIMEOUT)
    assert check.returncode == 0, err
    assert [p.name for p in tmp_path.iterdir()] == ["wind.csv"]


# Classes found by a second, unseen corpus (issue 18's acceptance): one test per class.

def test_an_out_of_scale_coefficient_is_a_bad_input_not_an_internal_error(tmp_path):
    """A controller gain of 1e300 makes every other coupling of the state matrix round-off:
    the eigenvalue analyses refuse it in one line (exit 2), not with a ValueError (exit 1)."""
    data = _one_damper()
    data["dampers"]["rmd"]["controller"]["gain"] = 1e300
    path = tmp_path / "huge_gain.toml"
    path.write_text(toml_dumps(data))
    for command in ("flutter", "margins"):
        code, out, err = run([command, str(path), "--json"])
        assert code == 2 and out == "", (command, err)
        assert err.count("ersa: error:") == 1 and "out of scale" in err, err


@pytest.mark.parametrize("argv, option", [
    (["fit-rfa", str(DERIVATIVES), "--lag-values", "0", "0.5"], "--lag-values"),
    (["fit-rfa", str(DERIVATIVES), "--weight-range", "1", "0"], "--weight-range"),
    (["fit-rfa", str(DERIVATIVES), "--lag-bounds", "1", "0"], "--lag-bounds"),
    (["fit-rfa", str(DERIVATIVES), "--weight", "-1"], "--weight"),
    (["fit-rfa", str(DERIVATIVES), "--section", str(EXAMPLE), "--mass-margin", "2"],
     "--mass-margin"),
    (["margins", str(EXAMPLE), "--damper", "rmd", "--pade-order", "0"], "--pade-order"),
    (["wind", "--duration", "5", "--span", "100", "--decay-u", "-1", "--out", "w.csv"],
     "--decay-u"),
    (["wind", "--duration", "5", "--components", "w", "--vertical-ratio", "-1", "--out",
      "w.csv"], "--vertical-ratio"),
    (["design", str(EXAMPLE), "--damper", "rmd", "--no-verify", "--min-damping", "2"],
     "--min-damping"),
])
def test_a_refused_option_value_names_the_option(tmp_path, monkeypatch, argv, option):
    """A value the library refuses is reported under the command's own option name."""
    monkeypatch.chdir(tmp_path)
    code, _, err = run(argv)
    errors = [line for line in err.splitlines() if line.startswith("ersa: error:")]
    assert code == 2 and len(errors) == 1 and errors[0].startswith(f"ersa: error: {option}: "), err
    assert not (tmp_path / "w.csv").exists()


def test_reproduce_checks_every_file_it_writes_before_the_work(tmp_path):
    """A folder where one of reproduce's files would go (not only report.md) is refused at
    once, naming that file, instead of after the whole reproduction."""
    (tmp_path / "results.json").mkdir()
    started = time.perf_counter()
    code, _, err = run(["reproduce", "--quick", "--out", str(tmp_path)])
    assert code == 2 and err.count("ersa: error:") == 1 and "results.json" in err, err
    assert time.perf_counter() - started < 10
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results.json"]


@pytest.mark.parametrize("argv", [
    ["wind", "--duration", "5", "--tu", "1.5", "--out", "w.csv"],
    ["scenario", str(EXAMPLE), "--damper", "rmd", "--duration", "5", "--tu", "1000"],
])
def test_a_turbulence_intensity_above_one_is_refused(tmp_path, monkeypatch, argv):
    """sigma_u above the mean speed reverses the wind: refused (exit 2, naming --tu), where
    it used to write a record or end a scenario in NaN criteria with exit 0."""
    monkeypatch.chdir(tmp_path)
    code, out, err = run(argv)
    assert code == 2 and out == "" and "ersa: error: --tu: " in err, err
    assert not (tmp_path / "w.csv").exists()


def test_a_boundary_from_rest_is_refused():
    """alpha0 = 0 releases the deck at rest, which never moves: refused naming --alpha0,
    where it used to print a boundary of '–' with exit 0."""
    code, out, err = run(["boundary", str(EXAMPLE), "--damper", "era", "--alpha0", "0",
                          "0.01", "--duration", "5", "--quiet", "--json"])
    assert code == 2 and out == "" and "ersa: error: --alpha0: " in err, err
