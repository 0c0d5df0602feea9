"""Where a batch of scenarios spends its CPU, stage by stage, and how each stage's CPU
grows when two processes run at once (issue 24, benchmarks/README.md).

``python benchmarks/stage_profile.py DURATION ROUNDS`` runs (b2)'s 18 jobs (the example's
3 dampers × 6 wind records, Tu = 5 %) sequentially and on 2 processes, alternating, and
prints per stage (wind record, wind interpolation, compiled RK4, bounds checks, step
check, criteria, …) the sequential CPU time, its page faults, the two shares' CPU
together, and their ratio: above 1, the stage slows down beside the other process. CPU
times are each thread's own (``time.thread_time``), so the load of a shared machine
changes them less than wall times; the ratio compares rounds of the same run.
"""

from __future__ import annotations

import functools
import json
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import ersa
from ersa import scenarios, workers
from ersa.scenarios import Scenario, run_scenarios
from ersa.sim import compiled, integrators

SPENT: dict[str, list[float]] = {}


def _now() -> tuple[float, float]:
    return time.thread_time(), float(resource.getrusage(resource.RUSAGE_THREAD).ru_minflt)


def _timed(name: str, fn):
    @functools.wraps(fn)
    def inner(*args, **kwargs):
        start = _now()
        try:
            return fn(*args, **kwargs)
        finally:
            end = _now()
            spent = SPENT.setdefault(name, [0.0, 0.0])
            spent[0] += end[0] - start[0]
            spent[1] += end[1] - start[1]
    return inner


def instrument(folder: Path) -> None:
    """Wrap each stage in a timer; a forked child writes its timers to ``folder``."""
    Scenario.wind = _timed("wind record", Scenario.wind)
    scenarios.performance_criteria = _timed("criteria", scenarios.performance_criteria)
    for name, label in (("_wind_samples", "wind interpolation"),
                        ("_first_violation", "bounds checks"),
                        ("_check_step", "step check"), ("_run", "run (all of it)")):
        setattr(integrators, name, _timed(label, getattr(integrators, name)))
    compiled.NativeFunction.__call__ = _timed("compiled RK4", compiled.NativeFunction.__call__)
    send = workers._send

    def sending(fd, pipe, results):
        (folder / f"{os.getpid()}.json").write_text(json.dumps(SPENT))
        return send(fd, pipe, results)
    workers._send = sending


def main(duration: float, rounds: int) -> None:
    folder = Path(tempfile.mkdtemp(prefix="ersa-stages-"))
    instrument(folder)
    config = ersa.load_config(ersa.example_path())
    jobs = [(name, Scenario(duration=duration, turbulence_intensity=0.05, seed=seed))
            for seed in range(1, 7) for name in config.dampers]
    run_scenarios(config, jobs[:len(config.dampers)], threads=1)  # build and compile
    sequential, shares = [], []
    for _ in range(rounds):
        SPENT.clear()
        run_scenarios(config, jobs, threads=1)
        sequential.append({k: list(v) for k, v in SPENT.items()})
        time.sleep(0.3)
        SPENT.clear()
        for old in folder.glob("*.json"):
            old.unlink()
        run_scenarios(config, jobs, threads=2, parallel="processes")
        workers.reap_children()
        child = json.loads(next(folder.glob("*.json")).read_text())
        shares.append((dict(SPENT), child))
        time.sleep(0.3)
    print(f"{len(jobs)} scenarios of {duration:g} s, {rounds} rounds, load "
          f"{os.getloadavg()[0]:.1f}; medians [ms]")
    print(f"{'stage':20s} {'sequential':>10s} {'faults':>8s} {'2 shares':>9s} {'ratio':>6s}")
    for name in sorted(sequential[0], key=lambda k: -sequential[0][k][0]):
        alone = float(np.median([s[name][0] for s in sequential]))
        faults = float(np.median([s[name][1] for s in sequential]))
        both = float(np.median([p.get(name, [0.0])[0] + c.get(name, [0.0])[0]
                                for p, c in shares]))
        print(f"{name:20s} {1e3 * alone:10.1f} {faults:8.0f} {1e3 * both:9.1f} "
              f"{both / alone if alone > 0 else float('nan'):6.2f}")


if __name__ == "__main__":
    main(float(sys.argv[1]) if len(sys.argv) > 1 else 300.0,
         int(sys.argv[2]) if len(sys.argv) > 2 else 5)
