"""Mode tracking (ersa.flutter.tracking): modes close in frequency are never merged, and
p-k on a span with two pairs of modes 2 % apart equals an independent modal p-k
(tests/reference_solvers.py; numpy and scipy's Hankel functions only: the modal equations
with Theodorsen's Q(k) at each k, eigenvector tracking by MAC, an iteration on k per mode)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from reference_solvers import ModalPK
from scipy.special import hankel2

import ersa
from ersa.flutter import critical_speed
from ersa.flutter.tracking import (
    Assignment,
    Encounters,
    Modes,
    continue_modes,
    track_modes,
    track_sweep,
)
from ersa.io import toml_dumps

SPAN, RHO, B_HALF, MASS, INERTIA = 1624.0, 1.25, 15.5, 17800.0, 2.10e6

# mode: frequency [Hz], h and α as coefficients of sin(nπx/L), n = 1, 2
PAIRS = {
    "VS1": (0.1317, {"h": (1.0, 0.1)}),
    "VA1": (0.1345, {"h": (0.0, 1.0)}),
    "TS1": (0.2784, {"alpha": (1.0, 0.0), "h": (0.02, 0.0)}),
    "TA1": (0.2815, {"alpha": (0.1, 1.0)}),
}
ZETA = 0.005


def _write_span(tmp_path, names, aero=None):
    x = np.linspace(0.0, SPAN, 33)
    columns = {}
    for name in names:
        for component, (a1, a2) in PAIRS[name][1].items():
            columns[f"{name}.{component}"] = (a1 * np.sin(np.pi * x / SPAN)
                                             + a2 * np.sin(2 * np.pi * x / SPAN))
    lines = ["x," + ",".join(columns)] + [
        ",".join(f"{v:.17g}" for v in (xi, *(c[i] for c in columns.values())))
        for i, xi in enumerate(x)]
    tag = "_".join(names)
    (tmp_path / f"{tag}.csv").write_text("\n".join(lines) + "\n")
    data = {"section": {"mass": MASS, "inertia": INERTIA, "half_width": B_HALF},
            "structure": {"model": "modal", "span": SPAN, "mode_shapes": f"{tag}.csv",
                          "modes": {n: {"frequency": PAIRS[n][0], "damping_ratio": ZETA}
                                    for n in names}},
            "air": {"density": RHO}, "aero": aero or {"model": "theodorsen"}}
    path = tmp_path / f"{tag}.toml"
    path.write_text(toml_dumps(data))
    return ersa.load_config(path)


# --------------------------------------------------------------- the independent modal p-k
def _theodorsen(k: float) -> np.ndarray:
    """Q(k) of the flat plate, (−A_L b, M_L) = πρv²b² Q (h/b, α) (mid-chord axis)."""
    C = hankel2(1, k) / (hankel2(1, k) + 1j * hankel2(0, k))
    return np.array([[k**2 - 2j * C * k, -(2 * C + 1j * k * (1 + C))],
                     [1j * C * k, k**2 / 8 - 0.5j * k + C * (1 + 0.5j * k)]])


def modal_pk(names) -> ModalPK:
    """The independent modal p-k (tests/reference_solvers.py) of the span of ``names``,
    with Theodorsen's Q(k) of :func:`_theodorsen`."""
    h, alpha = (np.array([PAIRS[n][1].get(c, (0.0, 0.0)) for n in names])
                for c in ("h", "alpha"))
    omega = 2 * math.pi * np.array([PAIRS[n][0] for n in names])
    return ModalPK(h, alpha, SPAN, MASS, INERTIA, omega, np.full(len(names), ZETA), B_HALF,
                   RHO, _theodorsen)


@pytest.fixture(scope="module")
def independent():
    return {names: modal_pk(list(names)).flutter_speed(120.0, 0.25)
            for names in (("VS1", "VA1", "TS1", "TA1"), ("VS1", "TS1"))}


# --------------------------------------------------------------------------- the tests
@pytest.mark.parametrize("v_range, v_step", [((1.0, 150.0), 0.5), ((30.0, 150.0), 1.0),
                                             ((50.0, 100.0), 0.5), ((60.0, 150.0), 2.0),
                                             ((50.0, 150.0), 5.0)])
def test_pk_on_modes_two_percent_apart_equals_an_independent_modal_pk(tmp_path, independent,
                                                                      v_range, v_step):
    """Two pairs 2 % apart (0.1317/0.1345 Hz, 0.2784/0.2815 Hz): every start speed and
    step gives the independent p-k's flutter speed to 0.1 %, and the tracked modes never
    take the same eigenvalue (nearest-eigenvalue matching lost the critical mode here
    and reported 70.4 m/s from 50 m/s against 63.6 m/s)."""
    config = _write_span(tmp_path, list(PAIRS))
    result = ersa.pk_critical_speed(config, v_range=v_range, v_step=v_step, tol=1e-4)
    expected = independent[("VS1", "VA1", "TS1", "TA1")]
    assert result.kind == "flutter"
    assert result.v_crit == pytest.approx(expected, rel=1e-3)
    values = result.eigenvalues
    gaps = np.abs(values[:, :, None] - values[:, None, :])
    gaps[:, np.arange(4), np.arange(4)] = np.inf
    assert np.min(gaps) > 1e-3 * np.min(np.abs(values))
    assert len(set(result.labels)) == 4
    assert not any("come together" in w for w in result.warnings)  # told apart clearly


@pytest.mark.parametrize("v_range", [(1.0, 150.0), (50.0, 150.0)])
def test_with_the_pair_partners_removed_pk_still_agrees(tmp_path, independent, v_range):
    config = _write_span(tmp_path, ["VS1", "TS1"])
    result = ersa.pk_critical_speed(config, v_range=v_range, tol=1e-4)
    assert result.v_crit == pytest.approx(independent[("VS1", "TS1")], rel=1e-3)


def test_state_space_on_the_close_pairs(tmp_path, independent):
    """The state space (an RFA of Theodorsen's Q, so within the fit) gives the same speed
    to 0.5 %, its modes tracked one to one with four distinct labels."""
    config = _write_span(tmp_path, list(PAIRS))
    result = critical_speed(ersa.build_model(config), (50.0, 150.0), tol=1e-4)
    assert result.v_crit == pytest.approx(independent[("VS1", "VA1", "TS1", "TA1")],
                                          rel=5e-3)
    values = result.eigenvalues
    for row in values:
        assert np.unique(np.round(row, 12)).size == row.size
    assert len(set(result.labels)) == 4


def test_eigenvectors_keep_crossing_modes_apart():
    """Two modes of orthogonal shape whose frequencies cross: nearest-eigenvalue matching
    swaps them at the crossing, the tracker keeps each on its own line."""
    basis = np.linalg.qr(np.array([[1.0, 0.3], [0.2, 1.0]]))[0]

    def eigen(v):
        w1, w2 = 1.0 + 0.1 * v, 2.0 - 0.1 * v
        K = basis @ np.diag([w1**2, w2**2]) @ basis.T
        C = basis @ np.diag([0.02 * w1, 0.04 * w2]) @ basis.T
        A = np.block([[np.zeros((2, 2)), np.eye(2)], [-K, -C]])
        return np.linalg.eig(A)

    speeds = np.arange(0.0, 10.01, 1.0)
    values, vectors = eigen(0.0)
    up = np.flatnonzero(values.imag > 0)
    up = up[np.argsort(values[up].imag)]
    tracked, encounters = track_sweep(speeds, eigen, Modes(values[up], vectors[:, up]))
    assert tracked[:, 0].imag == pytest.approx(1.0 + 0.1 * speeds, rel=1e-3)
    assert tracked[:, 1].imag == pytest.approx(2.0 - 0.1 * speeds, rel=1e-3)
    assert not encounters.seen


def test_an_ambiguous_assignment_is_refined_to_the_floor_and_reported():
    """A step whose assignment never clears: the speed step is halved down to the floor,
    and the pair is reported once, at the first speed it was met, with its MAC."""
    from types import SimpleNamespace

    tried = []

    def step(v, modes):
        tried.append(v)
        return modes, Assignment(False, (1, 0), 0.97)

    encounters = Encounters()
    start = Modes(np.array([1.0j, 1.01j]), None)
    continue_modes(step, 0.0, start, 1.0, 0.25, encounters)
    assert sorted(set(tried)) == [0.25, 0.5, 0.75, 1.0]
    assert encounters.seen == {(0, 1): (0.25, 0.97)}
    result = SimpleNamespace(v_crit=None, unstable_at_lowest_speed=False, speeds=[0.0])
    (line,) = encounters.warnings(["VS1", "VA1"], "p-k", result)
    assert line.startswith("modes VS1 and VA1 come together near 0.25 m/s (MAC 0.97)")
    result = SimpleNamespace(v_crit=0.2, unstable_at_lowest_speed=False, speeds=[0.0])
    assert encounters.warnings(["VS1", "VA1"], "p-k", result) == ()  # above v_crit


def test_distance_only_tracking_is_one_to_one():
    """Without eigenvectors the eigenvalues are still assigned one to one: the nearest
    root of both modes goes to the nearer one, the other mode takes the other root."""
    tracked = track_modes([np.array([1.0j, 1.02j]), np.array([1.011j, 1.5j])])
    assert tracked[1].tolist() == [1.011j, 1.5j]


SLOW = pytest.mark.slow


# ------------------------------------------------- a 12-mode quasi-steady span of 446 m
def _span_446(tmp_path, zeta_torsion=(0.0895, 0.02, 0.02, 0.02)):
    """12 sine modes (4 vertical, 4 torsional with a little lateral motion, 4 lateral)
    of a 446 m span, B = 12.3 m, quasi-steady aerodynamics with the rotation lever: the
    exact model (no lag states) and its derivatives tabulated as a Scanlan CSV."""
    from ersa.rfa.quasisteady import QuasiSteadyCoefficients

    span, b = 446.0, 6.15
    x = np.linspace(0.0, span, 49)
    columns, modes = {}, {}
    frequencies = {"V": (0.30, 0.42, 0.75, 1.10), "T": (0.72, 1.30, 1.90, 2.50),
                   "L": (0.20, 0.55, 1.00, 1.60)}
    for i in range(4):
        sine = np.sin((i + 1) * np.pi * x / span)
        columns[f"V{i + 1}.h"] = sine
        columns[f"T{i + 1}.alpha"], columns[f"T{i + 1}.p"] = sine, 0.05 * sine
        columns[f"L{i + 1}.p"], columns[f"L{i + 1}.alpha"] = sine, 0.02 * sine
        for kind, zeta in (("V", 0.005), ("T", zeta_torsion[i]), ("L", 0.005)):
            modes[f"{kind}{i + 1}"] = {"frequency": frequencies[kind][i],
                                       "damping_ratio": zeta}
    lines = ["x," + ",".join(columns)] + [
        ",".join(f"{v:.17g}" for v in (xi, *(c[j] for c in columns.values())))
        for j, xi in enumerate(x)]
    (tmp_path / "span446.csv").write_text("\n".join(lines) + "\n")
    static = {"drag": 0.8, "lift": 0.1, "lift_slope": 5.0, "moment": 0.02,
              "moment_slope": 1.3}
    data = {"section": {"mass": 8000.0, "inertia": 2.54e5, "half_width": b},
            "structure": {"model": "modal", "span": span, "mode_shapes": "span446.csv",
                          "modes": modes},
            "air": {"density": 1.25}, "aero": {"model": "quasi-steady", "static": static}}
    (tmp_path / "exact.toml").write_text(toml_dumps(data))
    v_star = np.linspace(0.5, 40.0, 80)
    table = QuasiSteadyCoefficients(**static).scanlan(2 * math.pi / v_star)
    lines = ["V*," + ",".join(table)] + [
        ",".join(f"{v:.12g}" for v in (vs, *(t[i] for t in table.values())))
        for i, vs in enumerate(v_star)]
    (tmp_path / "qs446.csv").write_text("\n".join(lines) + "\n")
    data["aero"] = {"model": "derivatives", "derivatives": "qs446.csv"}
    (tmp_path / "table.toml").write_text(toml_dumps(data))
    return tmp_path / "exact.toml", tmp_path / "table.toml"


@pytest.fixture(scope="module")
def span_446(tmp_path_factory):
    exact, table = _span_446(tmp_path_factory.mktemp("span446"))
    reference = critical_speed(ersa.build_model(ersa.load_config(exact)), (10.0, 200.0),
                               tol=1e-4)
    return table, reference


# two edges in the default suite (the widest range, and one starting above the flutter
# speed); the other three, about 25 s each, with -m slow
@pytest.mark.parametrize("v_range", [(60.0, 200.0), pytest.param((100.0, 200.0), marks=SLOW),
                                     pytest.param((130.0, 150.0), marks=SLOW),
                                     pytest.param((139.0, 200.0), marks=SLOW), (150.0, 200.0)])
def test_every_range_edge_of_the_446_m_span(span_446, v_range):
    """p-k on the tabulated quasi-steady derivatives from every start speed: the flutter
    speed of the exact (lag-free) quasi-steady state space to 0.1 %, with the divergence
    above it when the range holds it, or, above the flutter speed, "already unstable"
    (the divergence inside the range never reported in place of the flutter below).
    Nearest-eigenvalue matching lost the flutter mode from 100 m/s (143.8 m/s, T2)."""
    table, reference = span_446
    assert reference.kind == "flutter" and 135.0 < reference.v_crit < 145.0
    assert reference.v_divergence is not None and reference.v_divergence < 200.0
    result = ersa.pk_critical_speed(ersa.load_config(table), v_range=v_range, v_step=1.0,
                                    tol=1e-3)
    if v_range[0] < reference.v_crit:
        assert result.kind == "flutter"
        assert result.v_crit == pytest.approx(reference.v_crit, rel=1e-3)
        assert result.critical_mode == reference.critical_mode
        if v_range[1] > reference.v_divergence:
            assert result.v_divergence == pytest.approx(reference.v_divergence, rel=1e-3)
    else:
        assert result.v_crit is None and result.unstable_at_lowest_speed
        assert result.message.startswith(f"already unstable at {v_range[0]:g} m/s")
        assert result.critical_mode is None


def test_a_divergence_below_flutter_on_a_table_has_no_flutter_k(tmp_path, capsys):
    """Torsional damping high enough to put the divergence first: p-k reports it (its
    k = 0) and the note on the table's range names no flutter frequency instead of
    dividing by zero (a ZeroDivisionError before), through the command too."""
    import json

    from ersa.cli import main

    exact, table = _span_446(tmp_path, zeta_torsion=(0.4,) * 4)
    reference = critical_speed(ersa.build_model(ersa.load_config(exact)), (60.0, 200.0),
                               tol=1e-4)
    assert reference.kind == "divergence" and reference.v_flutter is None
    assert main(["flutter", str(table), "--method", "pk", "--v-range", "60", "200",
                 "--v-step", "1", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["kind"] == "divergence"
    assert result["v_crit"] == pytest.approx(reference.v_crit, rel=1e-3)
    assert result["k_crit"] == 0.0 and result["k_flutter"] is None
    assert any("outside the data" in w and "flutter frequency" not in w
               for w in result["warnings"])


def test_clear_minima_is_the_brute_force_assignment_where_it_is_clear():
    """The sweep's fast step against the assignment of least total cost over every
    permutation (itertools, an independent solver), and its clarity by hand: it gives
    those columns exactly when each mode's cost is at most CLEAR_RATIO times its best
    other candidate's, and None otherwise (the general path decides)."""
    import itertools

    from ersa.flutter.tracking import CLEAR_RATIO, clear_minima

    rng = np.random.default_rng(11)
    seen = {"clear": 0, "none": 0}
    for trial in range(400):
        n, m = int(rng.integers(1, 4)), int(rng.integers(3, 6))
        cost = rng.uniform(0.0, 1.0, (n, m))
        if trial % 2:  # make most rows clear: one candidate much nearer per mode
            picks = rng.permutation(m)[:n]
            cost[np.arange(n), picks] *= rng.uniform(0.0, 0.8)
        if trial % 7 == 0:
            cost[:, 0] = np.inf  # a conjugate: never a candidate
        best = min(itertools.permutations(range(m), n),
                   key=lambda p: sum(cost[i, j] for i, j in enumerate(p)))
        clear = True
        for i, j in enumerate(best):
            others = [cost[i, k] for k in range(m) if k != j]
            own = cost[i, j]
            clear &= own <= 1e-9 or own <= CLEAR_RATIO * min(others)
        columns = clear_minima(cost)
        if clear:
            assert columns is not None and tuple(columns) == best, (cost, best)
            seen["clear"] += 1
        else:
            assert columns is None, (cost, columns)
            seen["none"] += 1
    assert min(seen.values()) > 50  # both paths exercised


# ------------------------------------- the sweep's eigenvalue-only steps and their fallback
def _veering(v: float, coupling: float) -> np.ndarray:
    """Two modes whose frequencies 1 + 0.1 v and 2.06 − 0.1 v would cross at 5.3, coupled
    by ``coupling`` in K, so that they veer (their shapes swap over about 1 m/s)."""
    w1, w2 = 1.0 + 0.1 * v, 2.06 - 0.1 * v
    K = np.array([[w1**2, coupling], [coupling, w2**2]])
    C = np.diag([0.02 * w1, 0.04 * w2])
    return np.block([[np.zeros((2, 2)), np.eye(2)], [-K, -C]])


def _upper(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    values, vectors = np.linalg.eig(A)
    keep = np.flatnonzero(values.imag > 0)
    return values[keep], vectors[:, keep]


def _mac_reference(system, speeds: np.ndarray, sub: int = 64) -> np.ndarray:
    """Brute-force MAC tracking on a grid ``sub`` times finer than the sweep: at each
    point the permutation of least total (1 − MAC) + |Δλ|/|λ| over every permutation
    (itertools), the eigenvalues at the sweep's speeds."""
    import itertools

    def mac(a, b):
        return abs(np.vdot(a, b)) ** 2 / (np.vdot(a, a).real * np.vdot(b, b).real)

    values, vectors = _upper(system(speeds[0]))
    order = np.argsort(values.imag)
    values, vectors = values[order], vectors[:, order]
    out = [values]
    fine = np.linspace(speeds[0], speeds[-1], (len(speeds) - 1) * sub + 1)
    for i, v in enumerate(fine[1:], start=1):
        new, new_vectors = _upper(system(v))
        best = min(itertools.permutations(range(values.size)), key=lambda p: sum(
            1 - mac(vectors[:, a], new_vectors[:, b]) + abs(new[b] - values[a]) / abs(values[a])
            for a, b in enumerate(p)))
        values, vectors = new[list(best)], new_vectors[:, list(best)]
        if i % sub == 0:
            out.append(values)
    return np.array(out)


def _eigenvalue_only(system, speeds: np.ndarray) -> np.ndarray:
    """Continuity of the eigenvalues alone: each mode predicted linearly from its last
    two speeds, the permutation of least total |λ − λ̂|/|λ̂| (itertools)."""
    import itertools

    values = _upper(system(speeds[0]))[0]
    values = values[np.argsort(values.imag)]
    out, before = [values], None
    for v in speeds[1:]:
        new = _upper(system(v))[0]
        predicted = values if before is None else 2 * values - before
        best = min(itertools.permutations(range(values.size)), key=lambda p: sum(
            abs(new[b] - predicted[a]) / abs(predicted[a]) for a, b in enumerate(p)))
        before, values = values, new[list(best)]
        out.append(values)
    return np.array(out)


def _tracked_by_eigenvalues(system, speeds):
    """``track_sweep`` given every speed's eigenvalues, and the speeds at which it asked
    for eigenvectors."""
    calls = []

    def eigen(v):
        calls.append(float(v))
        return np.linalg.eig(system(v))

    values, vectors = np.linalg.eig(system(speeds[0]))
    up = np.flatnonzero(values.imag > 0)
    up = up[np.argsort(values[up].imag)]
    every = np.linalg.eigvals(np.array([system(v) for v in speeds]))
    tracked, encounters = track_sweep(speeds, eigen, Modes(values[up], vectors[:, up]),
                                      values=every)
    return tracked, calls, encounters


@pytest.mark.parametrize("coupling", [0.15, 0.2])
def test_a_veering_pair_the_eigenvalues_would_misassign_is_decided_by_the_eigenvectors(
        coupling):
    """A veering pair over about one sweep step: continuity of the eigenvalues alone (even
    with a linear predictor) follows the wrong roots past it, against a brute-force MAC
    tracking on a 64 times finer grid. The sweep's eigenvalue-only steps see that the
    assignment is not clear there and ask for the eigenvectors, at those speeds only, and
    then give the reference's modes at every speed."""
    system = lambda v: _veering(v, coupling)  # noqa: E731
    speeds = np.arange(0.0, 14.01, 1.0)
    reference = _mac_reference(system, speeds)
    assert not np.allclose(_eigenvalue_only(system, speeds), reference, rtol=1e-9)
    tracked, calls, encounters = _tracked_by_eigenvalues(system, speeds)
    assert tracked == pytest.approx(reference, rel=1e-9)
    assert not encounters.seen
    # the first steps (no predictor yet), and the veering until the eigenvalues agree
    # with the eigenvectors again; by eigenvalue alone from 10 m/s on
    assert any(4.5 <= v <= 6.5 for v in calls)
    assert all(v <= 2.0 or 4.0 <= v <= 9.0 for v in calls), calls


def test_modes_far_apart_need_eigenvectors_only_for_the_first_steps():
    """Two well separated modes (the veering case with its frequencies 1 and 3 apart): the
    sweep asks for eigenvectors only for its first two steps, which have no predictor,
    and tracks them as the brute-force MAC reference does."""
    def system(v):
        w1, w2 = 1.0 + 0.05 * v, 3.0 - 0.05 * v
        K = np.array([[w1**2, 0.1], [0.1, w2**2]])
        return np.block([[np.zeros((2, 2)), np.eye(2)], [-K, -0.02 * np.eye(2)]])

    speeds = np.arange(0.0, 10.01, 0.5)
    tracked, calls, _ = _tracked_by_eigenvalues(system, speeds)
    assert tracked == pytest.approx(_mac_reference(system, speeds, 8), rel=1e-9)
    assert calls == [0.5, 1.0]
