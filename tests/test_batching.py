"""Batches on workers give the results of one run after the other, bit for bit (issue 24,
item 3): forked processes (:func:`ersa.workers.fork_map`) and threads, for scenarios,
their comparison table, free vibrations and the flutter boundary; results come back whole
from a child (arrays through its memory file, writable, in order), a child's error is
raised here, and a wind record does not depend on the BLAS threads around it. No timing
is tested here: ``ersa bench`` (b2) measures what each way pays."""

from __future__ import annotations

import math
import os
import sys

import numpy as np
import pytest

import ersa
import ersa.numerics
from ersa import workers
from ersa.boundary import BoundarySettings, flutter_boundary
from ersa.errors import SimulationError
from ersa.numerics import single_threaded_blas
from ersa.scenarios import Scenario, _shares, compare_dampers, run_scenarios
from ersa.sim import SimulationSettings, integrators, simulate_batch
from ersa.sim import compiled as jit
from ersa.wind import generate_wind

linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"),
                                reason="processes are forked on Linux only")


@pytest.fixture(autouse=True)
def fork_any_batch(monkeypatch):
    """The batches here are small (a few seconds of runs): fork them all the same."""
    monkeypatch.setattr(integrators, "FORK_STEPS", 0)


def same_run(a, b) -> None:
    assert a.diverged == b.diverged and a.t_diverged == b.t_diverged
    assert np.array_equal(a.time, b.time)
    assert np.array_equal(a.states, b.states, equal_nan=True)
    assert np.array_equal(a.outputs, b.outputs, equal_nan=True)


def same_criteria(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for key in a:
        assert a[key] == b[key] or (math.isnan(a[key]) and math.isnan(b[key])), key


@linux_only
def test_this_test_process_can_fork():
    """Else the tests below would compare threads, or sequential runs, with themselves."""
    assert workers.can_fork()


CASES = {  # (seeds, extra job): the shares of 2 processes
    "whole scenarios": ((1, 2), False),  # one seed each
    "uneven": ((1, 2), True),  # 4 + 4 + 2 runs: 6 and 4
    "one scenario split": ((3,), False),  # 4 runs: both make its wind and bare run
}


@linux_only
@pytest.mark.parametrize("parallel", ["processes", "threads"])
@pytest.mark.parametrize("case", list(CASES))
def test_batched_scenarios_equal_sequential_ones_bit_for_bit(example, parallel, case):
    """A Monte Carlo over wind records with three dampers (each bare run shared by its
    dampers): every array and criterion as in the sequential batch, the shared wind and
    bare run still shared, whether a process gets whole scenarios or part of one."""
    seeds, extra = CASES[case]
    jobs = [(d, Scenario(duration=12.0, turbulence_intensity=0.2, seed=s))
            for s in seeds for d in ("era", "rmd", "memd")]
    if extra:
        jobs.append(("era", Scenario(duration=12.0, turbulence_intensity=0.1, seed=5)))
    keys = [ersa.numerics.content_key(scenario) for _, scenario in jobs]
    split = [sum(key in share for share in _shares(keys, dict.fromkeys(keys, True), 2))
             for key in dict.fromkeys(keys)]
    assert max(split) == (2 if case == "one scenario split" else 1)
    sequential = run_scenarios(example, jobs, threads=1)
    batched = run_scenarios(example, jobs, threads=2, parallel=parallel)
    for got, want in zip(batched, sequential, strict=True):
        assert (got.damper, got.scenario) == (want.damper, want.scenario)
        assert np.array_equal(got.wind.u, want.wind.u)
        same_run(got.controlled, want.controlled)
        same_run(got.uncontrolled, want.uncontrolled)
        same_criteria(got.criteria, want.criteria)
    assert batched[0].uncontrolled is batched[2].uncontrolled
    assert batched[0].wind is batched[1].wind
    if len(seeds) > 1:
        assert batched[0].uncontrolled is not batched[3].uncontrolled
    # arrays that came from a child are ordinary, writable numpy arrays
    batched[1].controlled.states[0, 0] += 1.0


@linux_only
def test_compare_table_does_not_depend_on_the_workers(example):
    j1 = {name: (0.0, "not computed here") for name in example.dampers}
    tables = [compare_dampers(example, (0.05, 0.2), duration=10.0, j1=j1, threads=t,
                              parallel=p) for t, p in ((1, None), (2, "processes"),
                                                       (3, "processes"), (2, "threads"))]
    assert tables[0] == tables[1] == tables[2] == tables[3]


@linux_only
def test_free_vibrations_on_processes_equal_sequential_ones_with_a_divergence(example):
    """simulate_batch in 2 and 3 processes against 1 worker; the run at 62 m/s flutters
    and ends early (a shorter view of its array in the child)."""
    model = ersa.build_model(example, "era")
    wind = generate_wind(35.0, 0.2, 40.0, 0.02, seed=3)
    speeds = [30.0, 62.0, 35.0, 38.0, 33.0]
    args = (model, speeds, 40.0, [{"alpha": 0.01}] * 5)
    one = simulate_batch(*args, winds=[wind.samples] * 5,
                         settings=SimulationSettings(threads=1))
    assert [r.diverged for r in one] == [False, True, False, False, False]
    assert one[1].t_final < 40.0
    for threads in (2, 3):
        many = simulate_batch(*args, winds=[wind.samples] * 5,
                              settings=SimulationSettings(threads=threads))
        for a, b in zip(one, many, strict=True):
            same_run(a, b)


@linux_only
def test_the_boundary_does_not_depend_on_how_its_runs_are_shared(example, monkeypatch):
    """Table 1's bisection with each step's batch forked (workers=1) against every run
    one after the other."""
    import ersa.boundary as boundary

    settings = BoundarySettings(duration=60.0, tol=0.5)
    alpha0 = [0.0035, 0.0349, 0.1745]
    forked = flutter_boundary(example, "era", alpha0, settings, workers=1)
    monkeypatch.setattr(boundary, "SimulationSettings",
                        lambda **kw: SimulationSettings(threads=1, **kw))
    alone = flutter_boundary(example, "era", alpha0, settings, workers=1)
    assert forked.v_crit == alone.v_crit and forked.evaluations == alone.evaluations


@linux_only
def test_fork_map_keeps_order_and_returns_whole_objects():
    big = np.arange(300_000, dtype=float)
    results = workers.fork_map(lambda k: {"k": k, "a": big * k, "small": np.arange(k),
                                          "view": big[k::2]}, list(range(7)), 3)
    for k, r in enumerate(results):
        assert r["k"] == k
        assert np.array_equal(r["a"], big * k) and np.array_equal(r["small"], np.arange(k))
        assert np.array_equal(r["view"], big[k::2])
    assert workers.fork_map(str, [], 2) == []
    assert workers.fork_map(str, [1], 2) == ["1"]


@linux_only
def test_result_arrays_made_in_a_child_come_back_without_loss():
    def made(k: int):
        a = workers.result_array((1000, 3))
        a[:] = k
        return a[: 10 + k]  # a prefix view, as a diverged run returns
    got = workers.fork_map(made, list(range(4)), 2)
    for k, a in enumerate(got):
        assert a.shape == (10 + k, 3) and np.all(a == k)
        a[0, 0] = -1.0  # writable here: a private mapping of the child's file
    assert workers.result_array((2, 2)).shape == (2, 2)  # here: numpy.empty


@linux_only
def test_result_arrays_of_both_shares_come_back_apart_and_writable():
    """Arrays of many sizes made in this process's share and in the child's (in its
    results file, one past any page boundary) keep their values and are writable."""
    sizes = [(5, 3), (1000, 7), (7_000_000, 1), (3, 1), (20_000, 9), (1, 1)]

    def made(k: int):
        arrays = [workers.result_array(shape) for shape in sizes]
        for j, a in enumerate(arrays):
            a[:] = 100 * k + j
        return arrays
    got = workers.fork_map(made, list(range(4)), 2)
    for k, arrays in enumerate(got):
        for j, (a, shape) in enumerate(zip(arrays, sizes, strict=True)):
            assert a.shape == shape and np.all(a == 100 * k + j)
            a[-1] = -1.0


def test_without_huge_pages_restores_numpy_setting_after_nested_use():
    import numpy

    switch = numpy._core.multiarray._set_madvise_hugepage
    before = switch(True)
    try:
        with ersa.numerics.without_huge_pages():
            with ersa.numerics.without_huge_pages():
                assert switch(False) is False  # off inside (and left off)
            assert switch(False) is False  # still off: the outer user holds it
        assert switch(True) is True  # restored by the last user
    finally:
        switch(before)


def test_reused_heap_nests_and_changes_no_result(example):
    """The heap's thresholds are the caller's business only: a run inside nested
    ``reused_heap`` blocks equals one outside bit for bit, and the last user undoes it."""
    model = ersa.build_model(example, "era")
    wind = (np.linspace(0.0, 20.0, 1001), np.sin(np.linspace(0.0, 20.0, 1001)))
    outside = ersa.simulate(model, 35.0, 20.0, {"alpha": 0.01}, wind=wind)
    with ersa.numerics.reused_heap():
        with ersa.numerics.reused_heap():
            inside = ersa.simulate(model, 35.0, 20.0, {"alpha": 0.01}, wind=wind)
        assert ersa.numerics._HEAP.users == 1
    assert ersa.numerics._HEAP.users == 0
    same_run(outside, inside)


def _violation_by_definition(block: np.ndarray, limits: np.ndarray) -> int | None:
    """The first column with a value that is not finite or beyond its state's bound."""
    for j in range(block.shape[1]):
        for i in range(block.shape[0]):
            x = float(block[i, j])
            if not math.isfinite(x) or abs(x) > float(limits[i]):
                return j
    return None


def test_bounds_check_screen_agrees_with_its_definition():
    """The divergence check's one-pass screen (|x| / bound < 1) gives the first sample
    outside the bounds exactly as the definition, at the edges too: a value equal to
    its bound (inside), the next float above it (outside, though the ratio rounds to 1),
    NaN, infinities, infinite and zero bounds, on chunks laid out as a run's (the
    transpose of C-ordered rows) and as plain arrays."""
    rng = np.random.default_rng(3)
    limits = np.array([1.0, 20.0, 1e6, np.inf, 0.0])
    above = np.nextafter(1e6, np.inf)
    cases = []
    for value, row in [(1.0, 0), (-1.0, 0), (np.nextafter(1.0, 2.0), 0), (20.0, 1),
                       (above, 2), (-above, 2), (1e6, 2), (np.nan, 1), (np.inf, 3),
                       (-np.inf, 0), (1e300, 3), (0.0, 4), (-0.0, 4), (5e-324, 4)]:
        for at in (0, 7, 49):
            rows = 0.5 * rng.standard_normal((50, 5)) * np.array([1.0, 1.0, 1.0, 1.0, 0.0])
            rows[at, row] = value
            cases.append(rows)
    cases.append(np.zeros((50, 5)))
    for rows in cases:
        for block in (rows.T, np.ascontiguousarray(rows.T)):
            assert integrators._first_violation(block, limits) == \
                _violation_by_definition(block, limits)


@linux_only
def test_fork_map_restores_the_collector_and_leaves_no_child_once_reaped():
    import gc

    assert gc.isenabled()
    assert workers.fork_map(str, [1, 2], 2) == ["1", "2"]
    assert gc.isenabled()
    gc.disable()
    try:
        workers.fork_map(str, [1, 2], 2)
        assert not gc.isenabled()
    finally:
        gc.enable()
    workers.reap_children()  # fork_map does not wait for its children's exits
    assert _children() == set()


@linux_only
def test_an_error_in_a_child_is_raised_here_and_no_child_is_left():
    def fail(k: int) -> int:
        if k == 1:  # a child's item (the first share is this process's)
            raise SimulationError(f"item {k} refused", "dt")
        return k
    workers.reap_children()  # the children of earlier calls, which end on their own
    before = _children()
    with pytest.raises(SimulationError, match="item 1 refused"):
        workers.fork_map(fail, [0, 1, 2, 3], 2)
    assert _children() == before

    def fail_here(k: int) -> int:
        if k == 0:
            raise ValueError("here")
        return k
    with pytest.raises(ValueError, match="here"):
        workers.fork_map(fail_here, [0, 1, 2, 3], 2)
    assert _children() == before


def _children() -> set[int]:
    """Process ids of this process's children (zombies included)."""
    found = set()
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as stat:
                    fields = stat.read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == os.getpid():
                found.add(int(entry))
    return found


@linux_only
def test_a_worker_does_not_fork_workers_of_its_own():
    assert workers.fork_map(lambda k: workers.can_fork(), [0, 1], 2) == [True, False]


def test_a_wind_record_does_not_depend_on_the_blas_threads_around_it():
    """The cosine sums run on one BLAS thread whoever calls them, so a record made inside
    a batch (one thread) is the one made alone."""
    alone = generate_wind(35.0, 0.05, 300.0, 0.02, seed=4, method="shinozuka")
    with single_threaded_blas():
        inside = generate_wind(35.0, 0.05, 300.0, 0.02, seed=4, method="shinozuka")
    assert np.array_equal(alone.u, inside.u)


def test_bad_batch_settings_are_refused():
    with pytest.raises(SimulationError, match="parallel must be auto or processes or threads"):
        SimulationSettings(parallel="mpi")
    for bad in (0, 1.5, True):
        with pytest.raises(SimulationError, match="threads must be a whole number"):
            SimulationSettings(threads=bad)


@linux_only
def test_a_batch_below_the_fork_threshold_stays_in_this_process(monkeypatch):
    monkeypatch.setattr(integrators, "FORK_STEPS", 1000)
    settings = SimulationSettings(parallel="processes")
    assert len(set(integrators.map_runs(lambda _: os.getpid(), [0, 1], settings,
                                        steps=999))) == 1
    assert len(set(integrators.map_runs(lambda _: os.getpid(), [0, 1], settings,
                                        steps=1000))) == 2


@pytest.mark.parametrize("layout", [(3, 3, 3), (3,) * 6, (1,), (5,), (4, 1), (2, 7, 1, 1)])
@pytest.mark.parametrize("workers", [2, 3])
def test_shares_hold_every_job_once_and_are_about_even(layout, workers):
    """Each job in one share; the largest share (runs, each held scenario's bare run
    counted) at most two runs above an even split of the work with the bare runs once."""
    keys = [f"s{k}" for k, n in enumerate(layout) for _ in range(n)]
    shares = _shares(keys, dict.fromkeys(keys, True), workers)
    jobs = sorted(i for share in shares for own in share.values() for i in own)
    assert jobs == list(range(len(keys)))
    for share in shares:
        assert all(keys[i] == key for key, own in share.items() for i in own)
    loads = [sum(len(own) + 1 for own in share.values()) for share in shares]
    even = (len(keys) + len(layout)) / workers
    assert max(loads) <= even + 2
    assert len(shares) == min(workers, len(keys))


@linux_only
def test_no_fork_beside_a_running_thread_of_the_program():
    """A lock held by another thread would stay held in a child: no fork while a
    (non-daemon) thread runs, nor from a thread other than the main one; a daemon
    service thread (as Dask leaves one) does not prevent it."""
    import threading

    stop = threading.Event()
    for daemon, expected in ((False, False), (True, True)):
        thread = threading.Thread(target=stop.wait, daemon=daemon)
        thread.start()
        try:
            assert workers.can_fork() is expected
        finally:
            stop.set()
            thread.join()
        stop.clear()
    seen = []
    thread = threading.Thread(target=lambda: seen.append(workers.can_fork()))
    thread.start()
    thread.join()
    assert seen == [False]


@linux_only
def test_auto_takes_threads_for_compiled_rk4_and_processes_otherwise(monkeypatch):
    """The default way (parallel "auto"): threads where the steps are compiled RK4 (they
    release the GIL), processes for CVODES and the virtual machine, whose calls hold it;
    an explicit way is kept. Checked by where the runs run: one process id for threads."""
    assert SimulationSettings().parallel == "auto"
    assert SimulationSettings().resolved_parallel == ("threads" if jit.jit_enabled()
                                                      else "processes")
    assert SimulationSettings(integrator="cvodes").resolved_parallel == "processes"
    assert SimulationSettings(compiled=False).resolved_parallel == "processes"
    assert SimulationSettings(parallel="processes").resolved_parallel == "processes"
    assert SimulationSettings(parallel="threads", compiled=False).resolved_parallel == \
        "threads"
    # run_scenarios forks under "auto": its winds and criteria hold the GIL
    from ersa.scenarios import scenario_parallel
    assert scenario_parallel(SimulationSettings().parallel) == "processes"
    assert scenario_parallel("threads") == "threads"
    monkeypatch.setattr(integrators, "FORK_STEPS", 0)
    pids = set(integrators.map_runs(lambda _: os.getpid(), [0, 1], SimulationSettings()))
    assert (pids == {os.getpid()}) if jit.jit_enabled() else (len(pids) == 2)
