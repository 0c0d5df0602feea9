"""Free coordinates in the linear flutter analysis: neutral, not flutter.

On examples/other_bridge.toml the ERA without controller has free arms (I_c = 0, gravity
compensated): no force acts on an arm, its momentum is a first integral, and the
linearised state matrix has four structural zero eigenvalues at every speed (two Jordan
blocks). Round-off put them at +1e-17 to +3e-9 1/s and ``ersa flutter --gamma 0.5`` read
"already unstable at 1 m/s". The analyses now remove the first integrals
(``ersa.flutter.statespace.conserved_reduction``) and report the arms as free coordinates.

Independent expectation, derived here and not from ersa: a free massless rod carries
force only along itself, so each arm's mass m moves with its hinge along the arm and not
across it (its transverse momentum is the first integral, zero about the equilibrium).
At arm angle γ (s = sin γ, c = cos γ) the hinges at x = ∓e_c move by (e_c α ∓ h) upward;
the masses add the inertia diag(2 m s², 2 m e_c² s²) to (h, α), and the compensated
weights, which act at the masses, move sideways by ±s c (e_c α ∓ h): a moment 2 m g s c h
on α (a circulatory stiffness, zero at γ = 0 and π, where the deck does not feel the arms
at all). With these 2×2 matrices Theodorsen's flutter determinant gives the flutter speed
and the quasi-steady plate (lift 2πρbU²α, moment πρb²U²α about mid-chord) the divergence.
"""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
from independent import first_flutter_crossing
from scipy.special import hankel2

import ersa
from ersa.cli import main
from ersa.flutter import critical_speed, pk_critical_speed
from ersa.flutter.statespace import conserved_reduction, operating_point, state_matrices

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
OTHER = EXAMPLES / "other_bridge.toml"
with OTHER.open("rb") as _file:
    _DATA = tomllib.load(_file)
RHO, SECTION, ARM = _DATA["air"]["density"], _DATA["section"], _DATA["dampers"]["era"]
G = 9.81
ANGLES = [0.0, 0.5, 1.0, math.pi / 2, 2.1, math.pi]


def _deck_with_free_arms(gamma: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """M, C, K [SI] of (h down, α nose-up) with the two free arms at angle γ (above)."""
    m, inertia = SECTION["mass"], SECTION["inertia"]
    w_h, w_a = 2 * math.pi * SECTION["frequency_vertical"], \
        2 * math.pi * SECTION["frequency_torsional"]
    m_c, e_c = ARM["mass"], ARM["eccentricity"]
    s, c = math.sin(gamma), math.cos(gamma)
    M = np.diag([m + 2 * m_c * s**2, inertia + 2 * m_c * e_c**2 * s**2])
    C = np.diag([2 * m * SECTION["damping_ratio_vertical"] * w_h,
                 2 * inertia * SECTION["damping_ratio_torsional"] * w_a])
    K = np.array([[m * w_h**2, 0.0], [-2 * m_c * G * s * c, inertia * w_a**2]])
    return M, C, K


def _theodorsen(k: float) -> complex:
    h1, h0 = hankel2(1, k), hankel2(0, k)
    return h1 / (h1 + 1j * h0)


def determinant_flutter(gamma: float) -> float:
    """Flutter speed [m/s] of the plate (pitch axis at mid-chord) on the 2×2 structure."""
    M, C, K = _deck_with_free_arms(gamma)
    b = SECTION["half_width"]
    q = math.pi * RHO * b**2

    def roots(k: float) -> np.ndarray:
        T = _theodorsen(k)
        aero = [[q * (-1 + 2j * T / k), q * b * (1j / k + 2 * T / k**2 + 1j * T / k)],
                [-q * b * 1j * T / k,
                 -q * b**2 * (1 / 8 - 0.5j / k + T / k**2 + 0.5j * T / k)]]
        # each entry a polynomial in ω of e^{iωt}: (−M + aero) ω² + i C ω + K
        e = [[[-M[i, j] + aero[i][j], 1j * C[i, j], K[i, j]] for j in range(2)]
             for i in range(2)]
        r = np.roots(np.polysub(np.polymul(e[0][0], e[1][1]), np.polymul(e[0][1], e[1][0])))
        return r[r.real > 0]

    return first_flutter_crossing(roots, b, xtol=1e-12)


def determinant_divergence(gamma: float) -> float:
    """U_D [m/s]: det [[k_h, 2πρbU²], [K_αh, k_α − πρb²U²]] = 0 (quasi-steady plate)."""
    _, _, K = _deck_with_free_arms(gamma)
    b = SECTION["half_width"]
    return math.sqrt(K[0, 0] * K[1, 1] / (math.pi * RHO * b**2 * K[0, 0]
                                          + 2 * math.pi * RHO * b * K[1, 0]))


@pytest.fixture(scope="module")
def other():
    return ersa.load_config(OTHER)


@pytest.fixture(scope="module")
def era(other):
    return ersa.build_model(other, "era")


def test_the_determinant_reproduces_the_bare_plate():
    """γ = 0: the arms are not felt; the bare plate's 70.7 m/s and 84.4 m/s (issue 20)."""
    assert determinant_flutter(0.0) == pytest.approx(70.75, abs=0.01)
    assert determinant_divergence(0.0) == pytest.approx(84.41, abs=0.01)


@pytest.mark.parametrize("gamma", ANGLES)
def test_free_arms_flutter_where_the_determinant_says(other, era, gamma):
    """p-k (Theodorsen's C(k) itself) within 0.05 % of the determinant, the state space
    (the RFA, 0.13 % off C(k) at the flutter frequency) within 0.3 %, at every arm angle;
    the divergence of both within 0.05 % of the quasi-steady plate's; the arms named."""
    v_f, v_d = determinant_flutter(gamma), determinant_divergence(gamma)
    pk = pk_critical_speed(other, "era", gamma=gamma, v_range=(1.0, 100.0))
    ss = critical_speed(era, (1.0, 100.0), state=operating_point(era, gamma))
    for result, tol in ((pk, 5e-4), (ss, 3e-3)):
        assert not result.unstable_at_lowest_speed, result.message
        assert result.kind == "flutter" and result.critical_mode == "torsion 1"
        assert result.v_crit == pytest.approx(v_f, rel=tol)
        assert result.v_divergence == pytest.approx(v_d, rel=5e-4)
        assert result.details["free_coordinates"] == ["gamma1", "gamma2"]
    assert abs(pk.v_crit - ss.v_crit) < 3e-3 * pk.v_crit


def test_the_removed_roots_are_the_structural_zeros_and_the_rest_unchanged(era):
    """At γ = 0.5 rad the arms' angles enter the deck's moment (the compensation's
    reaction), so no column of A is zero; four eigenvalues of the full A lie within 1e-8
    1/s of zero at every speed, and the reduced A has exactly the other ones."""
    x0 = operating_point(era, 0.5)
    matrices = [state_matrices(era, v, x0)[0] for v in (1.0, 50.5, 100.0)]
    gammas = [era.index(n) for n in ("gamma1", "gamma2")]
    assert np.all(np.max(np.abs(matrices[0][:, gammas]), axis=0) > 1e-3)
    reduction = conserved_reduction(matrices)
    assert reduction.removed.size == 4
    for A in matrices + [state_matrices(era, 72.0, x0)[0]]:
        full = np.linalg.eigvals(A)
        order = np.argsort(np.abs(full))
        assert np.all(np.abs(full[order[:4]]) < 1e-8)
        rest = np.sort_complex(full[order[4:]])
        reduced = np.sort_complex(np.linalg.eigvals(reduction.apply(A)))
        assert np.allclose(reduced, rest, rtol=1e-9, atol=1e-12)


def test_a_divergence_is_no_first_integral(other):
    """The bare quasi-steady plate diverges at U_D (a real root through zero at one speed):
    its singular A(U_D) has a left null vector, but not at the other speeds, so nothing is
    removed and the divergence is found at the formula's speed."""
    bare = ersa.build_model(other, None)
    v_d = determinant_divergence(0.0)
    matrices = [state_matrices(bare, v, bare.initial_state())[0]
                for v in (1.0, v_d, 100.0)]
    assert conserved_reduction(matrices).removed.size == 0
    result = critical_speed(bare, (1.0, 100.0))
    assert result.v_divergence == pytest.approx(v_d, rel=5e-4)
    assert result.details["free_coordinates"] == []


@pytest.mark.parametrize("gamma", ["0.5", "3.141592653589793"])
def test_cli_reports_the_flutter_not_the_free_arms(capsys, gamma):
    """The user's command: the flutter speed, not "already unstable at 1 m/s"."""
    assert main(["flutter", str(OTHER), "--damper", "era", "--gamma", gamma, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert "already unstable" not in out["message"]
    assert out["v_crit"] == pytest.approx(determinant_flutter(float(gamma)), rel=3e-3)
    assert out["free_coordinates"] == ["gamma1", "gamma2"]


@pytest.mark.parametrize("gamma", [0.5, 2.1])
def test_margins_of_the_passive_arms_see_the_same_flutter(era, gamma):
    """``ersa margins`` on the passive arms: no loop (zero gains: delay margin infinite,
    gain margins 0 to inf) and the linear critical speed with the actuator is the
    determinant's, not "no flutter" (it read a delay margin of 0 s and NaN gains)."""
    from ersa.margins import MarginSettings, compute_margins

    result = compute_margins(era, MarginSettings(v=60.0, gamma=gamma, curve_points=2))
    assert result.delay_margin == math.inf
    assert result.gain_margin_low == 0.0 and result.gain_margin_high == math.inf
    for v in (result.v_crit, result.v_crit_ideal):
        assert v == pytest.approx(determinant_flutter(gamma), rel=3e-3)


def test_robustness_sees_the_passive_arms_flutter():
    """The robustness study's own parametric A(v, θ) (the paper's bridge, measured
    derivatives): with passive arms at γ = 0.5 rad its nominal critical speed is the
    flutter analysis's (it read "unstable below the range", NaN), and its gradient by the
    implicit function theorem matches a central difference of the critical speed."""
    import dataclasses

    from ersa.robustness import RobustnessSettings, _sensitivities, prepare

    config = ersa.load_config(ersa.example_path())
    passive = dataclasses.replace(config.damper("era"), controller=None)
    problem = prepare(config, passive, RobustnessSettings(samples=3, gamma=0.5, tol=1e-6))
    xi = np.zeros((8, 3))
    v = problem.critical_speed(xi)
    model = ersa.build_model(config, passive)
    expected = critical_speed(model, (1.0, 100.0), state=operating_point(model, 0.5),
                              tol=1e-6).v_crit
    assert v == pytest.approx(expected, abs=1e-3)
    gradient = _sensitivities(problem, v)[1].reshape(xi.shape)
    step = 1e-3
    for index in [(2, 0), (1, 1)]:
        plus, minus = xi.copy(), xi.copy()
        plus[index], minus[index] = step, -step
        fd = (problem.critical_speed(plus) - problem.critical_speed(minus)) / (2 * step)
        assert gradient[index] == pytest.approx(fd, rel=2e-3, abs=1e-3)


@pytest.mark.parametrize("gamma", [0.5, 2.1])
def test_a_law_blind_to_the_arm_angles_leaves_a_cyclic_combination(gamma):
    """The paper's ERA law with its γ gains zeroed, at γ = 0.5 and 2.1 rad: the torques
    read α, α̇, γ̇ only, so turning both arms together (γ1 + γ2, whose compensation
    reactions on the deck cancel) enters no equation: a cyclic combination, not a column
    of A, with two roots within 1e-8 1/s of zero (before: "already unstable at 1 m/s" or a
    divergence at 3.9 m/s). Both methods agree to 0.1 %, and the static divergence is the
    bare deck's (the arms hold no steady torque: they would turn)."""
    import dataclasses

    config = ersa.load_config(ersa.example_path())
    era = config.damper("era")
    law = era.controller
    blind = dataclasses.replace(era, controller=dataclasses.replace(
        law, K1=(law.K1[0], law.K1[1], 0.0, law.K1[3]),
        K2=(law.K2[0], law.K2[1], 0.0, law.K2[3])))
    model = ersa.build_model(config, blind)
    x0 = operating_point(model, gamma)
    matrices = [state_matrices(model, v, x0)[0] for v in (1.0, 50.5, 100.0)]
    reduction = conserved_reduction(matrices)
    for A in matrices:
        full = np.linalg.eigvals(A)
        order = np.argsort(np.abs(full))
        assert np.all(np.abs(full[order[:reduction.removed.size]]) < 1e-8)
        assert np.abs(full[order[reduction.removed.size]]) > 1e-2
        assert np.allclose(np.sort_complex(np.linalg.eigvals(reduction.apply(A))),
                           np.sort_complex(full[order[reduction.removed.size:]]),
                           rtol=1e-9, atol=1e-12)
    ss = critical_speed(model, (1.0, 100.0), state=x0)
    pk = pk_critical_speed(config, blind, gamma=gamma, v_range=(1.0, 100.0))
    bare = critical_speed(ersa.build_model(config, None), (1.0, 100.0))
    for result in (ss, pk):
        assert result.kind == "flutter", result.message
        assert result.v_divergence == pytest.approx(bare.v_divergence, rel=1e-4)
    assert ss.v_crit == pytest.approx(pk.v_crit, rel=1e-3)


def test_cli_names_the_free_coordinates(capsys):
    assert main(["flutter", str(OTHER), "--damper", "era", "--gamma", "0.5"]) == 0
    out = capsys.readouterr().out
    assert "free coordinates (neutral zero roots, left out): gamma1, gamma2" in out
    assert main(["flutter", str(OTHER), "--damper", "none"]) == 0
    assert "free coordinates" not in capsys.readouterr().out


@pytest.mark.parametrize("own, removed", [(0.0, True), (-0.3, True), (0.2, False)])
def test_a_lone_state_is_dropped_only_where_it_cannot_grow(own, removed):
    """A state that feeds no other (its column zero off the diagonal) has the eigenvalue
    A_ii of its own (block triangular): dropped where that is a free integrator (0) or
    decays, kept where it grows, so that the max Re λ of the kept states is the system's
    own, by numpy's eigenvalues of the whole matrix."""
    from ersa.flutter.statespace import coupled_states

    A = np.array([[-0.1, 2.0, 0.0], [-3.0, -0.5, 0.0], [1.0, 1.0, own]])
    keep = coupled_states(A)
    assert (2 not in keep) == removed
    kept = np.linalg.eigvals(A[np.ix_(keep, keep)])
    dropped = [A[i, i] for i in range(3) if i not in keep]
    np.testing.assert_allclose(np.sort_complex(np.concatenate([kept, dropped])),
                               np.sort_complex(np.linalg.eigvals(A)), atol=1e-12)
    # the 2 x 2 block decays (Re λ = -0.3): a growing lone state sets the verdict
    assert kept.real.max() == pytest.approx(own if own > 0 else -0.3)


@pytest.mark.parametrize("spread", [1e-4, 1e4, 1e7])
def test_the_units_of_the_states_change_no_removal(other, era, spread):
    """The zero roots are the system's, not its states' units. Rescaled by a diagonal
    similarity D⁻¹ A D whose entries spread over ``spread`` (a span's lag rows are 10⁷
    times its structural ones), the ERA's free arms at γ = 0.5 rad still lose exactly the
    four roots numpy finds at zero, the reduced A has the other eigenvalues, and the bare
    plate with its lag states scaled likewise loses none (numpy: no root near zero). Before
    the balancing, relative to the largest entry the stiffness looked like round-off, and
    every modal coordinate of a span on measured derivatives was taken for a free one."""
    x0 = operating_point(era, 0.5)
    rng = np.random.default_rng(7)
    d = spread ** rng.uniform(0.0, 1.0, len(era.state_names))
    matrices = [state_matrices(era, v, x0)[0] / d[:, None] * d[None, :]
                for v in (1.0, 50.5, 100.0)]
    reduction = conserved_reduction(matrices)
    assert reduction.removed.size == 4
    for A in matrices:
        full = np.linalg.eigvals(A)
        order = np.argsort(np.abs(full))
        rest = np.sort_complex(full[order[4:]])
        reduced = np.sort_complex(np.linalg.eigvals(reduction.apply(A)))
        assert np.allclose(reduced, rest, rtol=1e-7, atol=1e-10)
        np.testing.assert_allclose(reduction.P @ reduction.Q, np.eye(reduction.keep.size),
                                   atol=1e-12)
    bare = ersa.build_model(other, None)
    lags = np.array([1.0 if n.startswith("ae") else 1.0 / spread for n in bare.state_names])
    plate = [state_matrices(bare, v, bare.initial_state())[0] / lags[:, None] * lags[None, :]
             for v in (1.0, 50.5, 100.0)]
    assert all(np.min(np.abs(np.linalg.eigvals(A))) > 1e-3 for A in plate)
    assert conserved_reduction(plate).removed.size == 0
