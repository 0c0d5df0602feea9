"""Set-up done once and batches that change nothing: models cached by content give the runs
of a freshly built model bit for bit, threads give the results of one run after the other,
and the modal forces as one matrix product equal Simpson's rule mode by mode (issue 24)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.integrate import simpson

import ersa
from ersa.models.system import clear_model_cache
from ersa.numerics import content_key
from ersa.scenarios import Scenario, compare_dampers, run_scenario, run_scenarios
from ersa.sim import SimulationSettings, simulate_batch
from ersa.structure import ModalStructure, Mode
from ersa.wind import generate_wind


def same_run(a, b) -> None:
    assert a.diverged == b.diverged
    assert np.array_equal(a.states, b.states, equal_nan=True)
    assert np.array_equal(a.outputs, b.outputs, equal_nan=True)


def test_content_key_sees_content_not_identity():
    """Equal content in other objects has one key; one ulp, one element, another class or
    a function (whose content is code) does not."""
    a = {"x": np.linspace(0.0, 1.0, 5), "c": (1.0, "s")}
    b = {"c": (1.0, "s"), "x": np.linspace(0.0, 1.0, 5)}
    assert content_key(a) == content_key(b)
    assert content_key(1.0) != content_key(np.nextafter(1.0, 2.0))
    assert content_key(np.arange(3.0)) != content_key(np.arange(3.0).astype(np.float32))
    assert content_key((1, 2)) != content_key([1, 2])
    assert content_key(lambda x: x) is None
    assert content_key(Mode("V1", 1.0)) == content_key(Mode("V1", 1.0))
    assert content_key(Mode("V1", 1.0)) != content_key(Mode("V1", 1.0 + 1e-15))
    again = dataclasses.make_dataclass("Mode", [("name", str), ("frequency", float)])
    assert content_key(again("V1", 1.0)) != content_key(
        dataclasses.make_dataclass("Mode", [("name", str), ("frequency", float)])("V1", 1.0))


def test_a_model_is_built_once_per_description_and_equals_a_fresh_build(example):
    """The same description (even reloaded, a new object) gives the cached model; another
    description (the deck 1 % heavier) a new one; and a scenario on the cached model is bit
    for bit the scenario on a model derived afresh."""
    first = ersa.build_model(example, "era")
    assert ersa.build_model(ersa.load_config(ersa.example_path()), "era") is first
    assert ersa.build_model(example, "era", turbulence=("u",)) is first  # the same input
    assert ersa.build_model(example, "era", turbulence=("u", "w")) is not first
    heavier = dataclasses.replace(example, section=dataclasses.replace(
        example.section, mass=1.01 * example.section.mass))
    assert ersa.build_model(heavier, "era") is not first
    scenario = Scenario(duration=30.0, turbulence_intensity=0.2)
    cached = run_scenario(example, "era", scenario)
    clear_model_cache()
    fresh_model = ersa.build_model(example, "era")
    assert fresh_model is not first
    fresh = run_scenario(example, "era", scenario)
    same_run(cached.controlled, fresh.controlled)
    same_run(cached.uncontrolled, fresh.uncontrolled)
    assert cached.criteria == fresh.criteria


def test_a_span_model_is_cached_though_its_structure_fills_its_caches():
    """A span model's structure keeps private caches (splines, weights) that its build
    fills: they are not content, so the next build finds the model."""
    config = ersa.load_config(ersa.example_path("multimode_span.toml"))
    before = content_key(config.structure)
    model = ersa.build_model(config, "rmd")
    config.structure.shape_at(np.array([100.0, 200.0]))
    assert content_key(config.structure) == before
    assert ersa.build_model(config, "rmd") is model
    assert ersa.build_model(ersa.load_config(ersa.example_path("multimode_span.toml")),
                            "rmd") is model


def test_threads_give_the_runs_of_one_after_the_other(example):
    """simulate_batch on 2 threads against 1, with a run that diverges among them."""
    model = ersa.build_model(example, "era")
    wind = generate_wind(35.0, 0.2, 40.0, 0.02, seed=3)
    speeds = [30.0, 62.0, 35.0, 38.0]
    args = (model, speeds, 40.0, [{"alpha": 0.01}] * 4)
    two = simulate_batch(*args, winds=[wind.samples] * 4, settings=SimulationSettings())
    one = simulate_batch(*args, winds=[wind.samples] * 4,
                         settings=SimulationSettings(threads=1))
    assert [r.diverged for r in one] == [False, True, False, False]
    for a, b in zip(one, two, strict=True):
        same_run(a, b)


def test_batched_scenarios_equal_sequential_ones(example):
    """run_scenarios (2 threads; Monte Carlo over seeds, several dampers) against
    run_scenario one by one; and a table of compare_dampers on 2 threads against 1."""
    jobs = [(d, Scenario(duration=20.0, turbulence_intensity=0.2, seed=s))
            for s in (1, 2) for d in ("era", "rmd", "memd")]
    batched = run_scenarios(example, jobs, threads=2)
    for (damper, scenario), got in zip(jobs, batched, strict=True):
        alone = run_scenario(example, damper, scenario)
        assert got.damper == damper and got.scenario == scenario
        same_run(got.controlled, alone.controlled)
        same_run(got.uncontrolled, alone.uncontrolled)
        assert got.criteria == alone.criteria
    # one bare-deck run per distinct scenario, shared by its dampers
    assert batched[0].uncontrolled is batched[1].uncontrolled
    assert batched[0].uncontrolled is not batched[3].uncontrolled
    j1 = {name: (0.0, "not computed here") for name in example.dampers}
    tables = [compare_dampers(example, (0.05, 0.2), duration=20.0, j1=j1, threads=t)
              for t in (1, 2)]
    assert tables[0] == tables[1]


@pytest.mark.parametrize("n_x", [41, 42])  # odd, and even (scipy's last-interval rule)
def test_modal_forces_equal_simpson_mode_by_mode(n_x):
    """Q_i = ∫ (F_h φh_i + M_α φα_i + F_p φp_i) dx by scipy's Simpson on each mode and each
    time apart, on uneven stations, for loads with and without the lateral column."""
    rng = np.random.default_rng(7)
    x = np.sort(rng.uniform(0.0, 300.0, n_x))
    x[0], x[-1] = 0.0, 300.0
    shapes = rng.standard_normal((n_x, 3, 4))
    structure = ModalStructure(300.0, x, shapes, tuple(Mode(f"M{i}", 1.0 + i) for i in range(4)))
    for n_c in (2, 3):
        forces = rng.standard_normal((5, n_x, n_c))
        got = structure.modal_forces(x, forces)
        expected = np.array([[simpson(np.sum(forces[t] * shapes[:, :n_c, m], axis=1), x=x)
                              for m in range(4)] for t in range(5)])
        np.testing.assert_allclose(got, expected, rtol=0,
                                   atol=1e-12 * np.abs(expected).max())
    one = structure.modal_forces(x, forces[0])  # no leading axis
    assert one.shape == (4,)
    np.testing.assert_allclose(one, got[0], rtol=1e-14)


@pytest.mark.parametrize("threads", [1, 2])
def test_run_scenarios_checks_its_jobs(example, threads):
    with pytest.raises(ersa.ErsaError, match="one uncontrolled run"):
        run_scenarios(example, [("era", Scenario(duration=5.0))], threads=threads,
                      uncontrolled=[None, None])


def test_too_many_steps_are_refused_before_anything_is_built(example):
    """A record of 3e11 samples is refused by its check, not after its models are
    prepared (which would allocate chunks of 3e10 steps)."""
    from ersa.sim.integrators import prepare

    with pytest.raises(ersa.ErsaError, match="samples; the limit"):
        run_scenarios(example, [("era", Scenario(duration=300.0, dt=1e-9))])
    with pytest.raises(ersa.ErsaError, match="steps; the limit"):
        prepare(ersa.build_model(example, "era"), 1e9, SimulationSettings())


def test_the_p_k_check_reads_the_selections_sweep(tmp_path, monkeypatch):
    """A cold ``ersa flutter`` on a derivative table solves the bare deck's p-k once: the
    check over 1–100 m/s reads the selection's over 1–150 m/s, which stopped at its first
    flutter inside 1–100. Its figures equal those of a p-k solved over 1–100 m/s alone."""
    from sparse_tables import sparse_table

    from ersa.flutter import aeromodel, critical_speed, pk_critical_speed

    sparse_table("plate").to_csv(tmp_path / "table.csv", notation="scanlan")
    s = ersa.load_config(ersa.example_path()).section
    (tmp_path / "deck.toml").write_text(
        f"[section]\nmass = {s.mass}\ninertia = {s.inertia}\nhalf_width = {s.half_width}\n"
        f"frequency_vertical = {s.frequency_vertical}\n"
        f"frequency_torsional = {s.frequency_torsional}\n"
        '[aero]\nmodel = "derivatives"\nderivatives = "table.csv"\n')
    monkeypatch.setenv("ERSA_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(aeromodel, "_MEMORY", {})
    monkeypatch.setattr(aeromodel, "_SWEEPS", {})
    config = ersa.load_config(tmp_path / "deck.toml")
    alone = pk_critical_speed(config, None, v_range=(1.0, 100.0), v_step=0.5)
    calls = []
    solve = aeromodel.pk_critical_speed
    monkeypatch.setattr(aeromodel, "pk_critical_speed",
                        lambda *a, **k: calls.append(k.get("v_range")) or solve(*a, **k))
    model = ersa.build_model(config, None, job=None)  # the selection: p-k over 1-150
    selection_calls = len(calls)
    assert (1.0, 150.0) in calls
    result = critical_speed(model, (1.0, 100.0), 0.5)
    check = aeromodel.derivative_check_cached(config, None, result, v_step=0.5)
    assert len(calls) == selection_calls  # no second p-k
    assert alone.v_crit is not None and alone.v_crit < 100.0
    assert check["v_crit_pk"] == alone.v_crit and check["kind_pk"] == alone.kind
    assert check["pk_warnings"] == list(alone.warnings)
    shared = aeromodel._shared_sweep(config, None, (1.0, 100.0), 0.5, None)
    for name in ("v_crit", "v_flutter", "v_divergence", "frequency_hz", "critical_mode",
                 "labels", "uncertain", "message"):
        assert getattr(shared, name) == getattr(alone, name), name
    # not shared where the narrower sweep differs: a range ending before the flutter
    assert aeromodel._shared_sweep(config, None, (1.0, 0.5 * alone.v_crit), 0.5, None) is None
    assert aeromodel._shared_sweep(config, None, (2.0, 100.0), 0.5, None) is None
    monkeypatch.setattr(aeromodel, "_SWEEPS", {})  # a new process: the check's own cache
    again = aeromodel.derivative_check_cached(config, None, result, v_step=0.5)
    assert len(calls) == selection_calls and again == check
