"""Benchmark: does ``ersa design --target-speed`` find a controller on bridges it was not
developed on, wherever a plain multi-start Nelder–Mead finds one? (issue 20)

    python benchmarks/design_bridges.py [--out results.json] [--baseline cache.json]
                                        [--sections NAME ...] [--dampers NAME ...]
                                        [--workdir DIR]

Five sections (mass 8–25 t/m, frequency ratio 1.5–3, B 20–40 m; Theodorsen's flat plate
and a bluff measured table, ``tests/sparse_tables.py``), among them the bridge of issue
20, each with ERA, RMD, MEMD and the shipped active mass damper
(``examples/active_mass_damper.py`` through ``[plugins]``). For every pair:

- the goal: stable from still air up to 1.15 × the better of the bare and the passive
  linear critical speeds;
- the baseline: a seeded multi-start Nelder–Mead (``scipy.optimize.minimize``) of the
  same controller structure (one static gain on the design models' measurements; for
  ERA one per vertex of ρ, ``--structure native``) on the spectral abscissa of the
  closed loop over the design models from no air up to the goal, its gain confirmed by
  ``ersa flutter --controller``;
- ersa: ``ersa design --target-speed GOAL`` (a new process, so the tree on PYTHONPATH is
  the one measured), its controller confirmed the same way, and its own input check.

It reports (a table and, with ``--out``, JSON); it asserts nothing. The baseline does
not depend on the ersa tree's design code, so ``--baseline FILE`` keeps it between
runs (on a branch and on main).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import optimize

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # tests/sparse_tables.py (after the ersa on PYTHONPATH)
    sys.path.append(str(ROOT))

GOAL_FACTOR = 1.15
DAMPERS = ("era", "rmd", "memd", "amd")
G = 9.81


@dataclass(frozen=True)
class Section:
    """A deck section: SI units per unit length (mass kg/m, inertia kg m²/m, B m, f Hz)."""

    name: str
    mass: float
    inertia: float
    width: float
    f_h: float
    f_a: float
    damping: float
    aero: str  # "theodorsen" or "bluff" (a measured table of tests/sparse_tables.py)
    era_mass: float | None = None  # kg/m per arm (default 1 % of the deck's)
    era_eccentricity: float | None = None  # m (default 0.8 b)


SECTIONS = (
    # the bridge of issue 20: bare flutter 70.7 m/s, static divergence 84.4 m/s
    Section("issue20", 14500.0, 1.1e6, 26.0, 0.14, 0.33, 0.005, "theodorsen",
            era_mass=145.0, era_eccentricity=11.0),
    Section("light", 8000.0, 3.2e5, 20.0, 0.20, 0.46, 0.005, "theodorsen"),
    Section("heavy", 25000.0, 3.6e6, 40.0, 0.10, 0.15, 0.005, "theodorsen"),
    Section("bluff30", 12000.0, 1.2e6, 30.0, 0.12, 0.36, 0.005, "bluff"),
    Section("bluff35", 20000.0, 2.4e6, 35.0, 0.09, 0.20, 0.005, "bluff"),
)


def description(section: Section, folder: Path) -> Path:
    """The description file of ``section`` with its four dampers (and its table)."""
    from ersa.io import toml_dumps

    b = section.width / 2
    aero: dict = {"model": "theodorsen"}
    if section.aero == "bluff":
        from tests.sparse_tables import sparse_table

        csv = folder / f"{section.name}_bluff.csv"
        sparse_table("bluff", points=9, noise=0.02, seed=1).to_csv(csv, notation="scanlan")
        aero = {"model": "derivatives", "derivatives": csv.name}
    aero["static"] = {"drag": 0.5, "lift": 0.05, "lift_slope": 5.0, "moment": 0.02,
                      "moment_slope": 1.2}
    md = 0.02 * section.mass
    data = {
        "section": {"mass": section.mass, "inertia": section.inertia, "half_width": b,
                    "frequency_vertical": section.f_h,
                    "frequency_torsional": section.f_a,
                    "damping_ratio_vertical": section.damping,
                    "damping_ratio_torsional": section.damping},
        "aero": aero,
        "plugins": {"amd": str(ROOT / "examples" / "active_mass_damper.py")},
        "dampers": {
            "era": {"type": "era", "mass": section.era_mass or 0.01 * section.mass,
                    "arm_length": 2.0,
                    "eccentricity": section.era_eccentricity or round(0.8 * b, 3)},
            "rmd": {"type": "rmd", "mass": md, "radius": 4.0},
            "memd": {"type": "memd", "mass": md},
            "amd": {"type": "amd:ActiveMassDamper", "mass": md,
                    "lever_arm": round(0.8 * b, 3), "frequency": section.f_a,
                    "damping_ratio": 0.05, "force_limit": round(1.4 * md * G, 1)},
        },
    }
    path = folder / f"{section.name}.toml"
    path.write_text(toml_dumps(data))
    return path


# ------------------------------------------------------------------ the commands
LAST_CPU = [0.0]  # CPU seconds of the last command (user + system), for loaded machines


def ersa(*args: str, timeout: float = 600.0) -> tuple[int, str, str, float]:
    """Run ``python -m ersa.cli ARGS`` in a new process: (exit code, stdout, stderr, wall
    s); its CPU time is left in ``LAST_CPU[0]``."""
    import resource

    def cpu() -> float:
        usage = resource.getrusage(resource.RUSAGE_CHILDREN)
        return usage.ru_utime + usage.ru_stime
    start, cpu0 = time.perf_counter(), cpu()
    try:
        run = subprocess.run([sys.executable, "-m", "ersa.cli", *args], capture_output=True,
                             text=True, timeout=timeout, env=os.environ.copy())
    except subprocess.TimeoutExpired:
        return -1, "", f"timed out after {timeout:g} s", time.perf_counter() - start
    LAST_CPU[0] = cpu() - cpu0
    return run.returncode, run.stdout, run.stderr, time.perf_counter() - start


def confirmed_speed(path: Path, damper: str, controller: Path | None) -> float | None:
    """The linear critical speed [m/s] by ``ersa flutter`` (with ``--controller``)."""
    args = ["flutter", str(path), "--damper", damper, "--v-range", "1", "200", "--json"]
    if controller is not None:
        args += ["--controller", str(controller)]
    code, out, err, _ = ersa(*args)
    if code != 0:
        return None
    v = json.loads(out).get("v_crit")
    return math.inf if v is None else float(v)


def bare_speed(path: Path) -> float | None:
    code, out, _, _ = ersa("flutter", str(path), "--damper", "none", "--v-range", "1",
                           "200", "--json")
    if code != 0:  # an older tree without --damper none: the model without a damper
        import ersa as lib
        from ersa.flutter import critical_speed

        config = lib.load_config(path)
        return critical_speed(lib.build_model(config, None), v_range=(1.0, 200.0)).v_crit
    v = json.loads(out).get("v_crit")
    return math.inf if v is None else float(v)


# ------------------------------------------------------------------ the baseline
def _scales(models) -> tuple[np.ndarray, np.ndarray]:
    """Input and measurement magnitudes from the open loop at the highest speed: the
    least-damped mode's measurements (α at 0.01 rad) and the input giving a state rate
    of that mode's size, so the search's variables are of order one."""
    m = max(models, key=lambda x: -1 if x.speed is None else x.speed)
    w, v = np.linalg.eig(m.A)
    mode = v[:, int(np.argmax(w.real))]
    ia = m.state_names.index("alpha") if "alpha" in m.state_names else 0
    mode = mode / abs(mode[ia]) * 0.01 if abs(mode[ia]) > 0 else mode / np.abs(mode).max()
    y = np.maximum(np.abs(m.C_meas @ mode), 1e-6 * np.abs(m.C_meas @ mode).max())
    rate = np.linalg.norm(m.A @ mode)
    u = np.array([rate / max(np.linalg.norm(m.B_u[:, i]), 1e-300)
                  for i in range(m.B_u.shape[1])])
    return u, y


def goal_models(path: Path, damper: str, goal: float) -> list:
    """The design models of the baseline: no air and 0.25–1 × the goal [m/s]."""
    import ersa as lib
    from ersa.design import design_models

    speeds = [None] + [float(f * goal) for f in (0.25, 0.5, 0.75, 1.0)]
    return design_models(lib.load_config(path), damper, speeds=speeds)


def abscissa_of(models, table: dict) -> float:
    """The largest real part [1/s] of the closed-loop poles of a state-feedback controller
    table (``gain``, or ``gain_high``/``gain_low`` per vertex) over ``models``."""
    worst = -math.inf
    for m in models:
        key = "gain" if "gain" in table else ("gain_low" if (m.vertex or 1.0) < 0
                                              else "gain_high")
        K = np.asarray(table[key], dtype=float)
        cols = [list(table["measurements"]).index(n) for n in m.measurement_names]
        eig = np.linalg.eigvals(m.A + m.B_u @ K[:, cols] @ m.C_meas)
        worst = max(worst, float(eig.real.max()))
    return worst


BOX_ALPHA = 0.0349
"""Initial rotation [rad] of the input limit's box: ``ersa design``'s ``--alpha0-box``."""


def input_limits(path: Path, damper: str) -> np.ndarray:
    """The damper's own bound of each |u_i| [SI] (inf: none)."""
    import ersa as lib

    config = lib.load_config(path)
    d = config.damper(damper)
    return np.array([math.inf if v is None else float(v)
                     for v in d.input_limits(config.section)], dtype=float)


def box_input_ratio(models, table: dict, u_max: np.ndarray, alpha0: float = BOX_ALPHA,
                    max_samples: int = 400_000) -> float:
    """max_i,t |u_i(t)| / u_max,i of the free response from α(0) = α0 (all else at rest)
    over ``models``: the peak the input limit of ``ersa design`` bounds on its box of
    initial states (an LMI certificate bounds it from above). By the modal expansion
    u(t) = K V e^{Λt} V⁻¹ x0 on a uniform grid of 16 samples per period of the fastest
    oscillating pole (the first 0.1 s at 1 ms, for stiff real poles) up to 8 time
    constants of the slowest pole, at most ``max_samples``, then the largest sample
    refined between its neighbours; inf where a loop is unstable. (A fixed 3000-point
    grid to an hour missed the crests of a 3.6 s oscillation when a slow lag pole set
    the horizon: r 0.96 where a march gives 1.11.)"""
    finite = np.isfinite(u_max)
    if not finite.any():
        return 0.0
    worst = 0.0
    for m in models:
        key = "gain" if "gain" in table else ("gain_low" if (m.vertex or 1.0) < 0
                                              else "gain_high")
        K = np.asarray(table[key], dtype=float)
        cols = [list(table["measurements"]).index(n) for n in m.measurement_names]
        Kx = K[:, cols] @ m.C_meas
        lam, V = np.linalg.eig(m.A + m.B_u @ Kx)
        if lam.real.max() >= 0:
            return math.inf
        x0 = np.zeros(m.A.shape[0])
        x0[m.state_names.index("alpha")] = alpha0
        c = np.linalg.solve(V, x0)
        T = min(8.0 / -lam.real.max(), 3600.0)
        step = max(math.pi / (8 * max(float(np.abs(lam.imag).max()), 1e-9)), T / max_samples)
        W = (Kx @ V) * c[None, :]
        for i in np.flatnonzero(finite):
            def response(t, a=W[i], lam=lam):
                return np.abs((a @ np.exp(lam[:, None] * t[None, :])).real)
            # the horizon: where the envelope sum |a_k| e^{Re l_k t} falls below the
            # peak of the first 30 s (nothing later can exceed it), at most T
            first = float(response(np.arange(0.0, min(30.0, T), min(step, 1e-2))).max())
            later = np.geomspace(1.0, max(T, 1.0), 400)
            envelope = np.abs(W[i]) @ np.exp(lam.real[:, None] * later[None, :])
            below = np.flatnonzero(envelope <= first)
            horizon = min(T, float(later[below[0]]) if below.size else T)
            t = np.concatenate([np.linspace(0.0, 0.1, 101),
                                np.arange(0.1, horizon + step, step)])
            u = response(t)
            j = int(np.argmax(u))
            fine = np.linspace(t[max(j - 1, 0)], t[min(j + 1, t.size - 1)], 201)
            top = max(float(u[j]), float(response(fine).max()), first)
            worst = max(worst, top / u_max[i])
    return worst


def nelder_mead_baseline(path: Path, damper: str, goal: float, *, starts: int = 4,
                         seed: int = 0, maxfev: int = 1500, limited: bool = False) -> dict:
    """Seeded multi-start Nelder–Mead of one static gain (per vertex for ERA) on the
    largest real part of the closed-loop poles over :func:`goal_models`.

    ``limited``: the fair baseline, which respects the damper's input limit as ersa does:
    the objective adds max(0, r − 1) [1/s per unit of r] for the box's peak ratio r of
    :func:`box_input_ratio`, and a gain counts as found only with r ≤ 1."""
    models = goal_models(path, damper, goal)
    u_max = input_limits(path, damper)
    scheduled = damper == "era"
    u, y = _scales(models)
    n_in, n_y = u.size, y.size
    scale = np.outer(u, 1 / y)
    n_par = n_in * n_y * (2 if scheduled else 1)
    names = list(models[0].measurement_names)

    def table(theta: np.ndarray) -> dict:
        k = theta.reshape(-1, n_in, n_y) * scale
        if scheduled:
            return {"type": "scheduled-state-feedback", "measurements": names,
                    "gain_high": k[0].tolist(), "gain_low": k[-1].tolist()}
        return {"type": "state-feedback", "measurements": names, "gain": k[0].tolist()}

    rng = np.random.default_rng(seed)
    started = time.perf_counter()
    best = (math.inf, None)
    tries = 0
    def objective(th: np.ndarray) -> float:
        a = abscissa_of(models, table(th))
        if not limited or not math.isfinite(a):
            return a
        r = box_input_ratio(models, table(th), u_max)
        return a + (max(0.0, r - 1.0) if math.isfinite(r) else 1e3)

    for start in [np.zeros(n_par)] + [rng.normal(0.0, 1.0, n_par) for _ in range(starts - 1)]:
        tries += 1
        res = optimize.minimize(objective, start,
                                method="Nelder-Mead",
                                options={"maxfev": maxfev, "xatol": 1e-6, "fatol": 1e-7,
                                         "adaptive": True})
        if res.fun < best[0]:
            best = (float(res.fun), res.x)
        if best[0] < -1e-3:  # stable with margin on every model: enough
            break
    found = table(best[1])
    return {"abscissa": abscissa_of(models, found), "starts": tries,
            "seconds": time.perf_counter() - started, "controller": found,
            "box_input_ratio": box_input_ratio(models, found, u_max), "limited": limited}


def write_controller(table: dict, path: Path) -> Path:
    from ersa.io import toml_dumps

    path.write_text(toml_dumps({"controller": table}))
    return path


# ------------------------------------------------------------------ one pair
def input_within_limit(summary: dict) -> bool | None:
    """The design's own check of its input bound (None: it states none)."""
    rows = [c for c in summary.get("constraints", []) if "input" in c.get("name", "")
            or c.get("name", "").startswith("peak ")]  # the tuner's: "peak F [N/m] ..."
    flags = [c.get("met") for c in rows if c.get("met") is not None]
    return None if not flags else all(flags)


def scenario_peaks(path: Path, damper: str, controller: Path) -> dict | None:
    """The peak |u| and |coordinate| of ``ersa verify``'s Tu = 5 % scenario (SI units)."""
    code, out, _, _ = ersa("verify", str(path), "--damper", damper, "--controller",
                           str(controller), "--alpha0", str(BOX_ALPHA), "--json")
    return json.loads(out).get("peaks") if code == 0 else None


def run_pair(path: Path, damper: str, goal: float, folder: Path, peaks: bool = True) -> dict:
    out = folder / f"{path.stem}_{damper}_ersa.toml"
    args = ["design", str(path), "--damper", damper, "--target-speed", f"{goal:.3f}",
            "--no-verify", "--json", "--out", str(out)]
    if damper == "era":
        args += ["--structure", "native"]
    code, stdout, stderr, seconds = ersa(*args)
    row = {"ersa_exit": code, "ersa_seconds": seconds, "ersa_cpu_seconds": LAST_CPU[0]}
    if code != 0:
        lines = [s for s in stderr.strip().splitlines() if s.strip()]
        row.update(ersa_found=False, ersa_speed=None,
                   ersa_message=lines[-1][:160] if lines else "")
        return row
    summary = json.loads(stdout)
    speed = confirmed_speed(path, damper, out)
    limit = input_within_limit(summary)
    try:  # the baseline's own checks too: a loop unstable from the start has no v_crit
        models = goal_models(path, damper, goal)
        abscissa = abscissa_of(models, summary["controller"])
        ratio = box_input_ratio(models, summary["controller"], input_limits(path, damper))
    except (KeyError, ValueError):
        abscissa = ratio = None
    row.update(ersa_speed=speed, ersa_input_ok=limit, ersa_status=summary.get("status"),
               ersa_abscissa=abscissa, ersa_box_input_ratio=ratio,
               ersa_method=summary.get("method"),
               ersa_scenario_peaks=scenario_peaks(path, damper, out) if peaks else None,
               ersa_box=(summary.get("requirements", {}).get("initial_state_box")
                         or [{}])[0],
               # the design's own input check, on the box it states (the lmi method
               # certifies a smaller box than BOX_ALPHA where the damper's limit needs it);
               # the ratio on the whole box is reported beside
               ersa_found=bool(speed is not None and speed >= goal and limit is not False
                               and (abscissa is None or abscissa < 0)))
    return row


def run(sections: list[str] | None = None, dampers: list[str] | None = None, *,
        folder: Path | None = None, cache: dict | None = None, peaks: bool = True,
        progress=None, cache_file: Path | None = None) -> list[dict]:
    """Every pair of ``sections`` × ``dampers`` (all by default): both baselines and ersa,
    one row each (see :func:`report`). ``cache`` holds the baselines by pair (filled in,
    and written to ``cache_file`` after each pair); ``progress`` receives each row's line."""
    folder = Path(folder or tempfile.mkdtemp(prefix="ersa-bridges-"))
    folder.mkdir(parents=True, exist_ok=True)
    cache = {} if cache is None else cache
    say = progress or (lambda _text: None)
    rows = []
    for section in (s for s in SECTIONS if sections is None or s.name in sections):
        path = description(section, folder)
        bare = bare_speed(path)
        for damper in dampers or DAMPERS:
            key = f"{section.name}/{damper}"
            passive = confirmed_speed(path, damper, None)
            known = [v for v in (bare, passive) if v is not None and math.isfinite(v)]
            goal = GOAL_FACTOR * max(known)
            row = {"pair": key, "bare": bare, "passive": passive, "goal": goal}
            for limited, tag in ((False, "free"), (True, "fair")):
                base = cache.get(f"{key}/{tag}")
                if base is None or abs(base["goal"] - goal) > 1e-6 * goal:
                    base = nelder_mead_baseline(path, damper, goal, limited=limited)
                    ctrl = write_controller(base["controller"], folder / (
                        f"{key.replace('/', '_')}_baseline_{tag}.toml"))
                    base.update(goal=goal, speed=confirmed_speed(path, damper, ctrl),
                                scenario_peaks=scenario_peaks(path, damper, ctrl)
                                if peaks else None)
                    base["found"] = bool(base["abscissa"] < 0 and base["speed"] is not None
                                         and base["speed"] >= goal
                                         and (not limited or base["box_input_ratio"] <= 1))
                    cache[f"{key}/{tag}"] = base
                row.update({f"{tag}_found": base["found"], f"{tag}_speed": base["speed"],
                            f"{tag}_seconds": base["seconds"],
                            f"{tag}_box_input_ratio": base["box_input_ratio"],
                            f"{tag}_scenario_peaks": base["scenario_peaks"]})
            row["baseline_found"] = row["fair_found"]
            row.update(run_pair(path, damper, goal, folder, peaks))
            rows.append(row)
            say(_line(row))
            if cache_file is not None:
                Path(cache_file).write_text(json.dumps(cache, indent=1))
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", help="write the results as JSON")
    parser.add_argument("--baseline", help="a JSON cache of the baselines (read and kept)")
    parser.add_argument("--sections", nargs="+", default=[s.name for s in SECTIONS])
    parser.add_argument("--dampers", nargs="+", default=list(DAMPERS))
    parser.add_argument("--workdir", help="folder of the descriptions (default: temporary)")
    parser.add_argument("--no-peaks", dest="peaks", action="store_false",
                        help="skip the scenario peaks (ersa verify) of every gain")
    args = parser.parse_args(argv)
    cache = {}
    if args.baseline and Path(args.baseline).exists():
        cache = json.loads(Path(args.baseline).read_text())
    rows = run(args.sections, args.dampers, folder=args.workdir and Path(args.workdir),
               cache=cache, peaks=args.peaks,
               progress=lambda line: print(line, file=sys.stderr, flush=True),
               cache_file=args.baseline and Path(args.baseline))
    print(report(rows))
    if args.out:
        from ersa.io import atomic_write_text

        atomic_write_text(args.out, json.dumps({"rows": rows}, indent=1))
    return 0


def _fmt(v) -> str:
    return "-" if v is None else ("inf" if v == math.inf else f"{v:.1f}")


def _yes(flag) -> str:
    return "yes" if flag else "no"


def _ratio(v) -> str:
    return "-" if v is None else ("inf" if not math.isfinite(v) else f"{v:.3g}")


def _line(row: dict) -> str:
    """One pair: each baseline's verdict, confirmed speed and box input ratio r (peak
    |u| / limit of the free response from the box; r > 1 exceeds the limit), then ersa's."""
    return (f"{row['pair']:<14} goal {_fmt(row['goal']):>6}"
            f"  NM {_yes(row['free_found'] and row['free_speed'] is not None):<3}"
            f" {_fmt(row['free_speed']):>6} r {_ratio(row['free_box_input_ratio']):>7}"
            f"  NM-fair {_yes(row['fair_found']):<3} {_fmt(row['fair_speed']):>6}"
            f" r {_ratio(row['fair_box_input_ratio']):>6}"
            f"  ersa {_yes(row['ersa_found']):<3} {_fmt(row.get('ersa_speed')):>6}"
            f" r {_ratio(row.get('ersa_box_input_ratio')):>6} {row['ersa_seconds']:6.1f} s"
            + (f" (cpu {row['ersa_cpu_seconds']:.1f} s)" if "ersa_cpu_seconds" in row else "")
            + (f"  ({row['ersa_message']})" if row.get("ersa_message") else ""))


def _within_box(row: dict) -> bool:
    """ersa's design keeps r <= 1 on the whole box (to the march's 1e-6)."""
    r = row.get("ersa_box_input_ratio")
    return r is not None and r <= 1 + 1e-6


def report(rows: list[dict]) -> str:
    """The table and the success counts against both baselines: the Nelder–Mead that
    ignores the input limit, and the fair one that respects it (r ≤ 1)."""
    lines = [_line(r) for r in rows]
    for tag, name in (("free", "the baseline that ignores the input limit"),
                      ("fair", "the fair baseline (within the input limit)")):
        base = [r for r in rows if r[f"{tag}_found"]]
        both = [r for r in base if r["ersa_found"]]
        extra = [r for r in rows if r["ersa_found"] and not r[f"{tag}_found"]]
        lines.append(f"ersa found {len(both)} of the {len(base)} pairs {name} found "
                     f"(and {len(extra)} more); {len(rows)} pairs")
    # the fair baseline's own rule for ersa too: r <= 1 on the whole box (the lmi method
    # may certify its limit on a smaller box only, which its own check counts as met)
    fair = [r for r in rows if r["fair_found"]]
    strict = [r for r in rows if r["ersa_found"] and _within_box(r)]
    lines.append(f"within the limit on the whole box (r <= 1, the fair baseline's rule): "
                 f"ersa found {sum(1 for r in strict if r['fair_found'])} of the {len(fair)} "
                 f"pairs the fair baseline found (and "
                 f"{sum(1 for r in strict if not r['fair_found'])} more)")
    times = [r["ersa_seconds"] for r in rows]
    cpu = [r["ersa_cpu_seconds"] for r in rows if "ersa_cpu_seconds" in r]
    if times:
        lines.append(f"time per design: median {np.median(times):.1f} s, most "
                     f"{max(times):.1f} s wall (target < 60 s)"
                     + (f"; CPU median {np.median(cpu):.1f} s, most {max(cpu):.1f} s"
                        if cpu else ""))
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
