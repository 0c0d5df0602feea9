"""p-k by continuation (ersa.flutter.continuation) against the full sweep (``solver="full"``,
``--method pk-full``) and against the independent modal p-k of tests/reference_solvers.py
(numpy only: the modal equations, Q(k) by its own formula, each mode iterated on k at every
speed with full eigendecompositions, picked by MAC).

The continuation must give the same flutter and divergence speeds as the full sweep to
0.05 %, follow the same roots mode by mode along the whole curve, and never merge modes."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from independent import example, rfa_transfer
from reference_solvers import ModalPK
from test_tracking import PAIRS, _span_446, _write_span, modal_pk

import ersa
from ersa.cli import main

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from bench import span_benchmark_config  # noqa: E402

AGREE = 5e-4  # the continuation against the full sweep (the 0.05 %)


def _same_speeds(fast, full):
    assert fast.kind == full.kind
    for key in ("v_crit", "v_flutter", "v_divergence"):
        a, b = getattr(fast, key), getattr(full, key)
        assert (a is None) == (b is None), key
        if a is not None:
            assert a == pytest.approx(b, rel=AGREE), key
    assert fast.critical_mode == full.critical_mode


# ------------------------------------------------------------------ two pairs 2 % apart
@pytest.fixture(scope="module")
def pairs_speed():
    return modal_pk(list(PAIRS)).flutter_speed(120.0, 0.25)


@pytest.mark.parametrize("v_range, v_step", [((1.0, 150.0), 0.5), ((50.0, 150.0), 5.0)])
def test_close_pairs_equal_the_full_sweep_and_the_independent_pk(tmp_path, pairs_speed,
                                                                 v_range, v_step):
    """The modes 2 % apart (0.1317/0.1345 Hz, 0.2784/0.2815 Hz): the continuation's
    flutter speed is the full sweep's to 0.05 % and the independent modal p-k's to 0.1 %,
    with four distinct modes (never one root for two), also with 5 m/s steps."""
    config = _write_span(tmp_path, list(PAIRS))
    fast = ersa.pk_critical_speed(config, v_range=v_range, v_step=v_step, tol=1e-4)
    full = ersa.pk_critical_speed(config, v_range=v_range, v_step=v_step, tol=1e-4,
                                  solver="full")
    _same_speeds(fast, full)
    assert fast.v_crit == pytest.approx(pairs_speed, rel=1e-3)
    values = fast.eigenvalues
    gaps = np.abs(values[:, :, None] - values[:, None, :])
    gaps[:, np.arange(4), np.arange(4)] = np.inf
    assert np.min(gaps) > 1e-3 * np.min(np.abs(values))
    assert len(set(fast.labels)) == 4
    assert not any("come together" in w for w in fast.warnings)
    assert fast.details["pk_solver"] == "continuation"
    assert fast.details["eigenproblems"] < 0.05 * full.details["eigenproblems"]


def test_the_whole_curve_follows_the_same_roots_mode_by_mode(tmp_path):
    """With ``whole_curve`` every mode's root at every speed of the sweep is the full
    sweep's (the same p-k fixed point, to 1e-7 of its size); by default the continuation
    stops at the first sweep speed past the flutter."""
    config = _write_span(tmp_path, list(PAIRS))
    full = ersa.pk_critical_speed(config, v_range=(1.0, 120.0), solver="full")
    whole = ersa.pk_critical_speed(config, v_range=(1.0, 120.0), whole_curve=True)
    short = ersa.pk_critical_speed(config, v_range=(1.0, 120.0))
    assert whole.labels == full.labels
    assert whole.eigenvalues.shape == full.eigenvalues.shape
    np.testing.assert_allclose(whole.eigenvalues, full.eigenvalues,
                               atol=1e-7 * np.max(np.abs(full.eigenvalues)))
    assert short.speeds[-1] == pytest.approx(short.v_crit, abs=0.5)
    np.testing.assert_allclose(short.eigenvalues, full.eigenvalues[:short.speeds.size],
                               atol=1e-7 * np.max(np.abs(full.eigenvalues)))


# ------------------------------------------------- sine modes of docs/span.md, the RFA
def sine_span_pk(config) -> ModalPK:
    """The independent modal p-k (tests/reference_solvers.py) of benchmarks' sine-mode
    span: each mode's harmonics as the bench builds them (see span_benchmark_config), the
    example's RFA read from its TOML as plain numbers (tests/independent.py)."""
    st, s = config.structure, config.section
    names = [m.name for m in st.modes]
    harmonics = max(2 * len(names) + 4, 8)
    h, alpha = np.zeros((len(names), harmonics)), np.zeros((len(names), harmonics))
    for i, name in enumerate(names):  # the bench's shapes: see span_benchmark_config
        n = i // 2 + 1
        if name.startswith("TS"):
            alpha[i, n - 1] = 1.0
            alpha[i, n + 2 - n % 2 - 1] += 1.0 / 3.0
        else:
            h[i, n - 1] = 1.0
    omega = np.array([m.omega for m in st.modes])
    zeta = np.array([m.damping_ratio for m in st.modes])
    return ModalPK(h, alpha, st.span, s.mass, s.inertia, omega, zeta, s.half_width,
                   config.air.density, rfa_transfer(example()["aero"]))


@pytest.mark.parametrize("n_modes", [6, pytest.param(10, marks=pytest.mark.slow)])
def test_a_sine_mode_span_equals_the_full_sweep_and_an_independent_pk(tmp_path, n_modes):
    """benchmarks' sine-mode span (docs/span.md; 6 and 10 coupled modes, the example's
    RFA): flutter and divergence speeds of the continuation equal the full sweep's to
    0.05 % and an independent numpy p-k's (and determinant's) to 0.1 %."""
    config = span_benchmark_config(tmp_path, n_modes)
    fast = ersa.pk_critical_speed(config, v_range=(1.0, 100.0), tol=1e-4)
    full = ersa.pk_critical_speed(config, v_range=(1.0, 100.0), tol=1e-4, solver="full")
    _same_speeds(fast, full)
    assert fast.kind == "flutter" and fast.v_divergence is not None
    independent = sine_span_pk(config)
    assert fast.v_flutter == pytest.approx(independent.flutter_speed(100.0, 0.5), rel=1e-3)
    assert fast.v_divergence == pytest.approx(independent.divergence_speed(100.0), rel=1e-3)


# ------------------------------------------- the 446 m quasi-steady span (its range edges)
@pytest.mark.parametrize("v_range", [pytest.param((60.0, 200.0), marks=pytest.mark.slow),
                                     (139.0, 200.0)])
def test_the_446_m_span_equals_the_full_sweep(tmp_path, v_range):
    """The 12-mode quasi-steady table of tests/test_tracking.py: the same flutter and
    divergence speeds as the full sweep to 0.05 %, also from a start speed just below the
    flutter speed (139 m/s)."""
    table = _span_446(tmp_path)[1]
    config = ersa.load_config(table)
    fast = ersa.pk_critical_speed(config, v_range=v_range, v_step=1.0, tol=1e-3)
    full = ersa.pk_critical_speed(config, v_range=v_range, v_step=1.0, tol=1e-3,
                                  solver="full")
    _same_speeds(fast, full)
    assert fast.kind == "flutter"


def test_pk_full_on_the_command_line(tmp_path, capsys):
    """``--method pk-full`` runs the full sweep and gives ``--method pk``'s speed; p-k
    stops at the first flutter unless ``--whole-curve`` is given."""
    _write_span(tmp_path, list(PAIRS))
    path = str(next(tmp_path.glob("*.toml")))
    out = {}
    for method, extra in (("pk", []), ("pk-full", []), ("pk", ["--whole-curve"])):
        assert main(["flutter", path, "--method", method, "--v-range", "40", "90",
                     "--json", *extra]) == 0
        out[(method, bool(extra))] = json.loads(capsys.readouterr().out)
    fast, full, whole = out[("pk", False)], out[("pk-full", False)], out[("pk", True)]
    assert fast["v_crit"] == pytest.approx(full["v_crit"], rel=AGREE)
    assert full["pk_solver"] == "full" and fast["pk_solver"] == "continuation"
    assert whole["sweep"]["v"] == full["sweep"]["v"]
    assert fast["sweep"]["v"][-1] < 90.0
