"""Signals, work limits, degenerate spans and meaningless requirements (issue 18, classes
2, 3, 5 and 6): each ends in one ``ersa: error:`` line with exit 2 naming the key or
option (or, where one exists, a correct answer), a signal in exit 130/143 with nothing
written, and no worker outlives its command.

The in-process runner and the process helpers are those of tests/test_bad_inputs.py.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
import tomllib
from concurrent.futures import process as cfp
from pathlib import Path

import numpy as np
import pytest
from test_bad_inputs import _children, _spawn, _wait_for, check_refused, run

import ersa
from ersa import cli
from ersa.errors import record_interrupt
from ersa.io import atomic_write_text, toml_dumps

EXAMPLE = Path(str(ersa.example_path()))
SPAN = Path(str(ersa.example_path("great_belt_span.toml")))
MODES = SPAN.with_name("great_belt_span_modes.csv")
WAIT = 60  # s: only a hang reaches it; each case normally ends in a few seconds


def _gone(pids: list[int]) -> bool:
    """No process of ``pids`` is running (a zombie waiting for its reaper counts as gone)."""
    for pid in pids:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if state != "Z":
            return False
    return True


def _one_line(err: bytes | str) -> list[str]:
    text = err.decode() if isinstance(err, bytes) else err
    assert "Traceback" not in text, text
    return [line for line in text.splitlines() if line.startswith("ersa:")]


# --------------------------------------------------------------------------- signals
def test_a_signal_a_solver_swallowed_still_ends_the_command(tmp_path, monkeypatch):
    """CasADi catches the exception of the signal handler: the recorded signal ends the
    command at the next write with exit 143, and the output is not written."""
    out = tmp_path / "c.toml"

    def swallowing_command(args):
        try:
            raise record_interrupt(signal.SIGTERM)  # what the handler does
        except BaseException:  # what IPOPT does with it: "User_Requested_Stop"
            pass
        atomic_write_text(out, "[controller]\n")
        return 0

    monkeypatch.setitem(cli.COMMANDS, "flutter", swallowing_command)
    code, stdout, err = run(["flutter", EXAMPLE])
    assert code == 143 and stdout == "" and len(_one_line(err)) == 1, err
    assert not out.exists() and not list(tmp_path.iterdir())
    monkeypatch.setitem(cli.COMMANDS, "flutter", lambda args: 0)
    assert run(["flutter", EXAMPLE])[0] == 0  # the next command starts without it


_IPOPT_SIGNAL = textwrap.dedent("""
    # ersa design --method tune, with the signal sent by another thread while it works:
    # at IPOPT's third iteration where an NLP is solved, or at the third evaluation of the
    # multi-start tuner's own BFGS (a tune from the LMI start ends in under 4 s), else 4 s
    # in, as a user's kill would reach it
    import os, signal, sys, threading
    import casadi as ca

    started = threading.Event()
    real = ca.nlpsol

    class Watch(ca.Callback):
        def __init__(self, nx, ng):
            ca.Callback.__init__(self)
            self.nx, self.ng, self.calls = nx, ng, 0
            self.construct("watch", {})
        def get_n_in(self): return ca.nlpsol_n_out()
        def get_n_out(self): return 1
        def get_name_in(self, i): return ca.nlpsol_out(i)
        def get_name_out(self, i): return "ret"
        def get_sparsity_in(self, i):
            name = ca.nlpsol_out(i)
            if name == "f": return ca.Sparsity.scalar()
            if name in ("x", "lam_x"): return ca.Sparsity.dense(self.nx)
            if name in ("g", "lam_g"): return ca.Sparsity.dense(self.ng)
            return ca.Sparsity(0, 0)
        def eval(self, arg):
            self.calls += 1
            if self.calls == 3:
                started.set()
            return [0]

    kept = []
    def nlpsol(name, plugin, problem, options):
        kept.append(Watch(problem["x"].numel(), problem["g"].numel()))
        return real(name, plugin, problem, {**options, "iteration_callback": kept[-1]})
    ca.nlpsol = nlpsol
    import ersa.design.tune as tune
    real_bfgs = tune.bfgs
    def bfgs(fun, x0, **options):
        calls = [0]
        def watched(theta):
            calls[0] += 1
            if calls[0] == 3:
                started.set()
            return fun(theta)
        return real_bfgs(watched, x0, **options)
    tune.bfgs = bfgs
    signum = getattr(signal, sys.argv[1])
    threading.Thread(target=lambda: (started.wait(4.0), os.kill(os.getpid(), signum)),
                     daemon=True).start()
    from ersa import cli
    sys.exit(cli.main(sys.argv[2:]))
""")


@pytest.mark.parametrize(("name", "code"), [("SIGTERM", 143), ("SIGINT", 130)])
def test_signal_during_tune_ends_it_without_output(tmp_path, name, code):
    import subprocess

    script = tmp_path / "tune_signal.py"
    script.write_text(_IPOPT_SIGNAL)
    out = tmp_path / "c.toml"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(Path(ersa.__file__).parents[1]), str(Path(__file__).parent)]))
    done = subprocess.run([sys.executable, str(script), name, "design", EXAMPLE, "--damper",
                           "rmd", "--method", "tune", "--no-verify", "--out", out],
                          capture_output=True, env=env, timeout=WAIT, check=False)
    assert done.returncode == code, done.stderr.decode()
    assert done.stdout == b"" and not out.exists()
    assert len(_one_line(done.stderr)) == 1, done.stderr.decode()


class _CutStderr:
    """Standard error whose next write stops halfway, as a signal's exception does when it
    arrives between ``print``'s text and newline (seen once in CI: the test above read
    'objective min-inputersa: interrupted (SIGINT)...', a line not starting 'ersa:')."""

    def __init__(self):
        self.text, self.cut = "", True

    def write(self, text: str) -> int:
        if self.cut:
            self.cut = False
            self.text += text[:len(text) // 2]
            raise KeyboardInterrupt
        self.text += text
        return len(text)

    def flush(self) -> None:
        pass


def test_a_signal_that_cuts_a_progress_line_short_still_has_its_own_line(monkeypatch):
    stderr = _CutStderr()
    monkeypatch.setattr(sys, "stderr", stderr)
    progress = "tune: 10 starts, 4 parameters, objective min-input"
    with pytest.raises(KeyboardInterrupt):
        cli.message(progress)
    assert cli._interrupted(signal.SIGINT) == 130
    assert stderr.text.splitlines() == [progress[:(len(progress) + 1) // 2],
                                        "ersa: interrupted (SIGINT); finished work is kept"]
    cli.message("next")  # a whole line leaves no line open
    assert cli._interrupted(signal.SIGTERM) == 143
    assert stderr.text.splitlines()[-2:] == ["next",
                                             "ersa: terminated (SIGTERM); finished work is kept"]


def _workers(argv: list) -> tuple:
    process = _spawn(argv)
    assert _wait_for(lambda: len(_children(process.pid)) >= 2, WAIT), "no workers started"
    return process, _children(process.pid)


ROBUSTNESS = ["robustness", EXAMPLE, "--damper", "rmd", "--samples", "4000", "--workers", "2"]
BOUNDARY = ["boundary", EXAMPLE, "--damper", "rmd", "--duration", "6000", "--alpha0", "0.0035",
            "0.0349", "--workers", "2", "--quiet"]


def test_sigterm_ends_robustness_and_its_workers_at_once():
    """The main process ends its pool instead of waiting for the chunks of samples."""
    process, workers = _workers(ROBUSTNESS)
    try:
        time.sleep(0.5)
        start = time.monotonic()
        process.send_signal(signal.SIGTERM)
        out, err = process.communicate(timeout=WAIT)
        seconds = time.monotonic() - start
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
    assert process.returncode == 143 and out == b"" and len(_one_line(err)) == 1, err
    assert seconds < 20, f"{seconds:.1f} s to stop"  # the samples alone take minutes
    assert _wait_for(lambda: _gone(workers), 10), "orphaned workers"


def _sleep(seconds: float) -> float:
    time.sleep(seconds)
    return seconds


def test_a_stopped_pool_leaves_nothing_for_the_exit_to_race():
    """A pool stopped in mid-work has its manager thread ended and its wake-up pipe closed
    when stop_pool returns: concurrent.futures' exit hook writes to that pipe without a
    lock, and an exit racing the thread's end printed an EBADF traceback after the one
    ``ersa: terminated`` line (seen once in CI, the test above)."""
    from ersa.workers import process_pool, stop_pool

    pool = process_pool(2)
    futures = [pool.submit(_sleep, 30.0) for _ in range(4)]
    assert _wait_for(lambda: sum(f.running() for f in futures) >= 2, WAIT)
    manager = pool._executor_manager_thread
    wakeup = pool._executor_manager_thread_wakeup
    start = time.monotonic()
    stop_pool(pool, finished=False)
    assert time.monotonic() - start < 10  # the tasks alone take 30 s
    assert not manager.is_alive() and wakeup._closed
    wakeup.wakeup()  # what the exit hook does: nothing now, not a write to a closed pipe


_EXIT_RACE = textwrap.dedent("""
    # the exit race with its window widened: the exit hook checks the pipe, then writes to
    # it 2 s later; a manager thread still running closes the pipe 1 s after it starts to
    import sys, time
    import concurrent.futures.process as cfp
    from ersa.workers import process_pool, stop_pool

    def wakeup(self):
        if not self._closed:
            if cfp._global_shutdown:  # the exit hook's call
                time.sleep(2.0)
            self._writer.send_bytes(b"")

    def close(self, close=cfp._ThreadWakeup.close):
        time.sleep(1.0)
        close(self)

    pool = process_pool(2)
    futures = [pool.submit(time.sleep, 30.0) for _ in range(4)]
    while sum(f.running() for f in futures) < 2:
        time.sleep(0.01)
    cfp._ThreadWakeup.wakeup, cfp._ThreadWakeup.close = wakeup, close
    if sys.argv[1] == "stop_pool":
        stop_pool(pool, finished=False)
    else:  # the pool ended as stop_pool did before: its workers, not its manager thread
        processes = list(pool._processes.values())
        pool.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            process.terminate()
        for process in processes:
            process.join(5)
    """)


@pytest.mark.skipif(not all(hasattr(cfp, name) for name in ("_ThreadWakeup", "_global_shutdown")),
                    reason="this Python's concurrent.futures has other internals")
def test_the_exit_race_with_its_window_widened():
    """The race itself, made certain: the exit of a process whose pool was ended without
    its manager thread prints the traceback (so the test can see it), that of one ended by
    stop_pool prints nothing."""
    def exit_of(how: str) -> str:
        done = subprocess.run([sys.executable, "-c", _EXIT_RACE, how], capture_output=True,
                              text=True, timeout=WAIT)
        return done.stderr

    assert "Traceback" in exit_of("workers only")
    assert exit_of("stop_pool") == ""


@pytest.mark.parametrize("argv", [ROBUSTNESS, BOUNDARY], ids=["robustness", "boundary"])
def test_workers_die_with_a_killed_parent(argv):
    """SIGKILL leaves the main process no chance to end its pool: the workers end
    themselves (PR_SET_PDEATHSIG, or a watchdog of the parent's id)."""
    process, workers = _workers(argv)
    try:
        process.kill()
        process.communicate(timeout=WAIT)
        assert _wait_for(lambda: _gone(workers), 10), "the workers outlived their parent"
    finally:
        for pid in workers:
            if not _gone([pid]):
                os.kill(pid, signal.SIGKILL)


def test_sigterm_during_a_plugin_import_is_a_signal_not_a_plugin_error(tmp_path):
    marker = tmp_path / "importing"
    (tmp_path / "slow.py").write_text(f"import pathlib, time\npathlib.Path({str(marker)!r})"
                                      ".touch()\ntime.sleep(120)\n")
    data = tomllib.loads(EXAMPLE.read_text())
    data["plugins"] = {"slow": "slow.py"}
    data["dampers"] = {"mine": {"type": "slow:Thing"}}
    (tmp_path / "plugin.toml").write_text(toml_dumps(data))
    process = _spawn(["flutter", tmp_path / "plugin.toml"])
    try:
        assert _wait_for(marker.exists, WAIT), "the plugin was never imported"
        process.send_signal(signal.SIGTERM)
        _, err = process.communicate(timeout=WAIT)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
    lines = _one_line(err)
    assert process.returncode == 143 and len(lines) == 1, err
    assert "importing" not in lines[0] and "SIGTERM" in lines[0]


# --------------------------------------------------------------------------- files
def _span_case(tmp_path: Path, edit=None, csv: str | None = None, name: str = "span") -> Path:
    """The span example (RMD alone) in ``tmp_path``, edited by ``edit(data)``, with the
    mode-shape file ``csv`` (text) or the example's."""
    data = tomllib.loads(SPAN.read_text())
    data["dampers"] = {"rmd": data["dampers"]["rmd"]}
    shapes = tmp_path / f"{name}_modes.csv"
    if csv is None:
        shapes.write_text(MODES.read_text())
    else:
        shapes.write_text(csv)
    data["structure"]["mode_shapes"] = shapes.name
    if edit is not None:
        edit(data)
    path = tmp_path / f"{name}.toml"
    path.write_text(toml_dumps(data))
    return path


def _scaled_modes(factor: float) -> str:
    lines = MODES.read_text().splitlines()
    rows = [",".join([r.split(",")[0], *(repr(float(v) * factor) for v in r.split(",")[1:])])
            for r in lines[2:]]
    return "\n".join([*lines[:2], *rows]) + "\n"


def _mode_file(tmp_path: Path, kind: str) -> str:
    """A mode-shape 'file' that is not an ordinary small table."""
    if kind == "dev_zero":
        return "/dev/zero"
    path = tmp_path / f"{kind}.csv"
    if kind == "fifo":
        os.mkfifo(path)
    else:  # sparse: 17 MiB on no disk
        with open(path, "wb") as handle:
            handle.truncate(17 * 2**20)
    return str(path)


@pytest.mark.parametrize(("kind", "words"), [("fifo", "not a regular file"),
                                             ("dev_zero", "not a regular file"),
                                             ("huge", "the limit of an input file")])
def test_mode_shape_file_is_read_by_the_bounded_reader(tmp_path, kind, words):
    target = _mode_file(tmp_path, kind)

    def edit(data):
        data["structure"]["mode_shapes"] = target
    check_refused(["flutter", _span_case(tmp_path, edit), "--json"], (target, words))


def _stations(n: int) -> str:
    x = np.linspace(0.0, 1624.0, n)
    s = np.sin(np.pi * x / 1624.0)
    return "x,VS1.h,TS1.alpha\n" + "".join(f"{a!r},{b!r},{b!r}\n" for a, b in
                                              zip(x.tolist(), s.tolist(), strict=True))


def test_too_many_stations_are_refused_before_any_matrix(tmp_path):
    from ersa.structure import MAX_STATIONS

    path = _span_case(tmp_path, csv=_stations(MAX_STATIONS + 1))
    check_refused(["flutter", path], ("span_modes.csv", f"{MAX_STATIONS + 1} stations",
                                      f"limit is {MAX_STATIONS}"))


def test_simpson_weights_take_linear_memory_and_agree_with_scipy():
    """The weights of 10⁵ stations (an n x n matrix would be 75 GiB) integrate any
    function as scipy's Simpson rule does, for odd and even counts alike."""
    from scipy.integrate import simpson

    from ersa.structure import span_weights

    rng = np.random.default_rng(3)
    for n in (*range(2, 12), 100_000, 100_001):
        x = np.cumsum(rng.uniform(0.1, 1.0, n))
        f = rng.standard_normal(n)
        assert span_weights(x) @ f == pytest.approx(simpson(f, x=x), rel=1e-10, abs=1e-10)


def test_many_stations_give_the_few_stations_answer(tmp_path):
    """5 000 stations of the same half-sine modes, with the RMD over the whole span (201
    quadrature points, not one device per station): the example's critical speed."""
    few = run(["flutter", _span_case(tmp_path, name="few"), "--json"])
    many = run(["flutter", _span_case(tmp_path, csv=_stations(5000), name="many"), "--json"])
    assert few[0] == many[0] == 0, many[2]
    assert json.loads(many[1])["v_crit"] == pytest.approx(json.loads(few[1])["v_crit"],
                                                          rel=1e-4)


def test_derivative_file_limit_is_the_documented_16_mib(tmp_path):
    """A 6 MB table (comments and all) is read; 17 MiB is refused, naming the limit."""
    text = EXAMPLE.with_name("great_belt_derivatives.csv").read_text()
    padded = tmp_path / "padded.csv"
    padded.write_text(("# " + "x" * 98 + "\n") * 60_000 + text)
    assert padded.stat().st_size > 6e6
    code, _, err = run(["fit-rfa", padded, "--method", "roger", "--lag-values", "0.2", "0.6",
                        "--json"])
    assert code == 0, err
    huge = tmp_path / "huge.csv"
    huge.write_text(text)
    with open(huge, "ab") as handle:
        handle.truncate(17 * 2**20)
    check_refused(["fit-rfa", huge, "--json"], ("huge.csv", "16.8 MB, the limit"))


# --------------------------------------------------------------------------- work limits
def _actuated(tmp_path: Path, **actuator) -> Path:
    data = tomllib.loads(EXAMPLE.read_text())
    data["dampers"]["era"]["actuator"] = actuator
    path = tmp_path / "actuated.toml"
    path.write_text(toml_dumps(data))
    return path


@pytest.mark.parametrize(("command", "actuator", "words"), [
    ("simulate", {"delay": 1e6}, ("dampers.era.actuator.delay", "limit is 2000 steps")),
    ("margins", {"delay": 1e3, "sample_time": 0.02},
     ("dampers.era.actuator.sample_time", "limit is 500 samples")),
    ("margins", {"sample_time": 1e-6}, ("dampers.era.actuator.sample_time", "500 samples")),
    ("margins", {"sample_time": 1e6}, ("dampers.era.actuator.sample_time", "floating point")),
])
def test_actuator_work_is_bounded(tmp_path, command, actuator, words):
    extra = ["--duration", "2"] if command == "simulate" else []
    check_refused([command, _actuated(tmp_path, **actuator), "--damper", "era", *extra,
                   "--json"], words)


LIMITS = [
    (["robustness", EXAMPLE, "--damper", "rmd", "--samples", "1000000000"],
     ("--samples", "100000")),
    (["robustness", EXAMPLE, "--damper", "rmd", "--functions", "100001"],
     ("--functions", "101")),
    (["robustness", EXAMPLE, "--damper", "rmd", "--seed", "-1"], ("--seed", "≥ 0")),
    (["robustness", EXAMPLE, "--damper", "rmd", "--truncation", "1e308"], ("--truncation",)),
    (["robustness", EXAMPLE, "--damper", "rmd", "--scatter", "1e308"], ("--scatter",)),
    (["robustness", EXAMPLE, "--damper", "rmd", "--workers", "100000"], ("--workers", "per core")),
    (["boundary", EXAMPLE, "--damper", "rmd", "--workers", "100000"], ("--workers", "per core")),
    (["verify", EXAMPLE, "--damper", "rmd", "--robust", "--seed", "-1"], ("--seed",)),
    (["wind", "--out", "{tmp}/w.csv", "--span", "1000", "--n-stations", "1000000"],
     ("--n-stations", "limit is 1e+07")),
    (["design", EXAMPLE, "--damper", "rmd", "--design-speeds",
      *[f"{20 + 0.1 * i:g}" for i in range(300)]], ("--design-speeds", "limit is 16")),
    (["design", EXAMPLE, "--damper", "rmd", "--max-input", "1e308"], ("--max-input", "1e+12")),
    (["design", EXAMPLE, "--damper", "rmd", "--target-speed", "1e308"],
     ("--target-speed", "1 to 150 m/s")),
    (["design", EXAMPLE, "--damper", "rmd", "--design-speeds", "30", "400"],
     ("--design-speeds", "1 to 150 m/s")),
    (["design", EXAMPLE, "--damper", "rmd", "--decay-rate", "1e308"], ("--decay-rate",)),
    (["design", EXAMPLE, "--damper", "rmd", "--h2-max", "1e308"], ("--h2-max",)),
    (["design", EXAMPLE, "--damper", "rmd", "--alpha0-box", "1e308"], ("--alpha0-box",)),
    (["flutter", EXAMPLE, "--damper", "era", "--gamma", "1e308"], ("--gamma", "one turn")),
    (["flutter", EXAMPLE, "--damper", "rmd", "--v-step", "1e308"], ("--v-step", "exceeds")),
    (["margins", EXAMPLE, "--damper", "memd", "--v", "1e308"], ("--v", "10000 m/s")),
    (["simulate", EXAMPLE, "--damper", "rmd", "--v", "1e308"], ("--v", "10000 m/s")),
    (["simulate", EXAMPLE, "--damper", "rmd", "--alpha0", "1e308"], ("--alpha0",)),
    (["boundary", EXAMPLE, "--damper", "rmd", "--alpha0", "1e308"], ("--alpha0", "pi/2")),
    (["fit-rfa", "--theodorsen", "--error-at", "nan", "--out", "{tmp}/rfa.toml"],
     ("--error-at",)),
]


@pytest.mark.parametrize(("argv", "words"), LIMITS,
                         ids=[f"{a[0]}{a[3] if len(a) > 3 else ''}{a[-2]}" for a, _ in LIMITS])
def test_work_beyond_a_documented_limit_is_refused(tmp_path, argv, words):
    argv = [str(a).replace("{tmp}", str(tmp_path)) for a in argv]
    check_refused([*argv, "--json"], words, files=tmp_path)


def test_a_huge_input_bound_is_no_bound():
    """--max-input far above any input the damper needs: the LMI stays solvable, and the
    design meets its target (before, 1e11 N m/m was reported as unmeetable)."""
    code, out, err = run(["design", EXAMPLE, "--damper", "rmd", "--no-verify", "--max-input",
                          "1e11", "--json"])
    assert code == 0, err
    summary = json.loads(out)
    assert summary["status"] == "optimal"
    speeds = summary["critical_speed"]
    assert speeds["statespace"] >= speeds["target"] > speeds["passive"]


# --------------------------------------------------------------------------- spans
def _no_torsion(data):
    del data["structure"]["modes"]["TS1"]


def _at_node(data):
    data["dampers"]["rmd"] |= {"position": 0.0, "length": 10.0}


def _zero_shape(data):
    data["dampers"]["rmd"] |= {"extent": [0.0, 800.0], "shape": "VS1.alpha"}


def _set(*path_value):
    *path, value = path_value

    def edit(data):
        node = data
        for key in path[:-1]:
            node = node[key]
        node[path[-1]] = value
    return edit


def _csv_without_ts1() -> str:
    return "".join(line.rsplit(",", 1)[0] + "\n" for line in MODES.read_text().splitlines())


SPANS = [  # (command, edit, mode-shape text, options, words)
    ("flutter", _at_node, None, [], ("dampers.rmd.position", "node of every mode")),
    ("simulate", _no_torsion, _csv_without_ts1(), ["--duration", "2"],
     ("--alpha0", "no torsional mode")),
    ("flutter", _zero_shape, None, [], ("dampers.rmd.shape", "zero everywhere")),
    ("flutter", _set("structure", "span", 1e-300), None, [], ("structure.span",)),
    ("flutter", _set("structure", "modes", "VS1", "frequency", 1e6), None, [],
     ("structure.modes.VS1.frequency", "100 Hz")),
    ("flutter", None, _scaled_modes(1e300), [], ("column VS1.*", "rescale")),
    ("flutter", None, None, ["--modes", "VS1", "VS1", "TS1"], ("--modes", "more than once")),
    ("placement", None, None, ["--positions", "812", "--length", "nan"], ("--length",)),
    ("placement", None, None, ["--positions", "812", "--length", "1e308"], ("--length",)),
    ("placement", None, None, ["--positions", "nan", "--length", "10"], ("--positions",)),
    ("simulate", _set("structure", "modes", "VS1", "frequency", 100.0), None,
     ["--duration", "2"], ("--dt", "RK4 needs dt <")),
]


@pytest.mark.parametrize(("command", "edit", "csv", "rest", "words"), SPANS,
                         ids=[f"{c}-{w[0]}" for c, _, _, _, w in SPANS])
def test_degenerate_span_is_one_line(tmp_path, command, edit, csv, rest, words):
    path = _span_case(tmp_path, edit, csv)
    check_refused([command, path, "--damper", "rmd", *rest, "--json"], words, files=tmp_path)


def test_a_device_at_a_node_leaves_the_bare_deck_speed(tmp_path):
    """At x = 0 every mode is zero: the device cannot move, so its critical speed is the
    bare deck's; at midspan the RMD raises it."""
    code, out, err = run(["placement", _span_case(tmp_path), "--damper", "rmd", "--positions",
                          "0", "812", "--length", "100", "--json"])
    assert code == 0, err
    study = json.loads(out)
    assert study["v_crit"][0] == study["bare"]
    assert study["v_crit"][1] > study["bare"]


def test_two_stations_of_uniform_modes_are_the_section_model(tmp_path):
    """Uniform shapes on two stations (the trapezoid): every spanwise integral is L times
    the section's, so with the RMD over the whole span the critical speed is the section
    model's (docs/span.md)."""
    code, out, err = run(["flutter", _span_case(tmp_path, csv="x,VS1.h,TS1.alpha\n"
                                                "0,0.1,0.1\n1624,0.1,0.1\n"), "--json"])
    assert code == 0, err
    section = run(["flutter", EXAMPLE, "--damper", "rmd", "--json"])
    assert json.loads(out)["v_crit"] == pytest.approx(json.loads(section[1])["v_crit"],
                                                      rel=1e-3)


@pytest.mark.parametrize("factor", [1e-6, 10.0])
def test_the_shape_scale_does_not_change_the_answer(tmp_path, factor):
    """Modal coordinates are defined up to a factor: within the accepted range the
    critical speed does not depend on it."""
    one = json.loads(run(["flutter", _span_case(tmp_path, name="one"), "--json"])[1])
    scaled = run(["flutter", _span_case(tmp_path, csv=_scaled_modes(factor), name="scaled"),
                  "--json"])
    assert scaled[0] == 0, scaled[2]
    assert json.loads(scaled[1])["v_crit"] == pytest.approx(one["v_crit"], rel=1e-6)


# --------------------------------------------------------------------------- requirements
REQUIREMENTS = [
    (["--gain-margin", "2", "0.5"], ("--gain-margin", "[0, 1]")),
    (["--gain-margin", "0.5", "0.8"], ("--gain-margin", "at least 1")),
    (["--gain-margin", "0.5", "nan"], ("--gain-margin", "finite")),
    (["--gain-margin", "0.5", "inf"], ("--gain-margin", "finite")),
    (["--min-delay-margin", "-1"], ("--min-delay-margin", "positive")),
    (["--min-delay-margin", "nan"], ("--min-delay-margin",)),
    (["--min-delay-margin", "inf"], ("--min-delay-margin",)),
    (["--min-boundary-speed", "0"], ("--min-boundary-speed",)),
    (["--margin-v", "-3"], ("--margin-v",)),
    (["--robust", "--v-required", "nan"], ("--v-required",)),
    (["--robust", "--max-loss", "1.5"], ("--max-loss",)),
]


@pytest.mark.parametrize(("rest", "words"), REQUIREMENTS,
                         ids=["".join(r) for r, _ in REQUIREMENTS])
def test_meaningless_requirement_is_refused(tmp_path, rest, words):
    out = tmp_path / "v.md"
    check_refused(["verify", EXAMPLE, "--damper", "rmd", "--out", out, *rest, "--json"],
                  words, files=tmp_path)
    assert not out.exists()


def test_limits_are_documented():
    """Every limit this file exercises is stated in docs/cli.md with its value."""
    from ersa.actuator import MAX_DELAY_STEPS
    from ersa.design.requirements import MAX_DESIGN_SPEEDS
    from ersa.margins import MAX_DELAY_SAMPLES
    from ersa.robustness import MAX_FUNCTIONS, MAX_SAMPLES
    from ersa.structure import MAX_FREQUENCY, MAX_STATIONS

    text = " ".join((Path(ersa.__file__).parents[1] / "docs" / "cli.md").read_text().split())
    section = text[text.index("**Limits.**"):text.index("**Interrupts.**")]
    for value in (MAX_STATIONS, MAX_DELAY_STEPS, MAX_DELAY_SAMPLES, MAX_SAMPLES,
                  MAX_FUNCTIONS, MAX_DESIGN_SPEEDS, int(MAX_FREQUENCY)):
        assert f"{value:,}".replace(",", " ") in section, value

