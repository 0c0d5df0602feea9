"""The equations of motion derived from the Lagrangian against the paper's Eqs. (8)–(11),
(27) and (28), typed here independently."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from reference_solvers import central_jacobian

import ersa

G = ersa.GRAVITY


def paper_era_accelerations(p, q, qd, M1, M2, force_h, moment):
    """Solve Eqs. (8)–(11) (with the compensation reaction of docs/theory.md §10.2) for q̈."""
    m, I, kh, ka, ch, ca_ = p["m"], p["I"], p["kh"], p["ka"], p["ch"], p["ca"]
    mc, e, b, Ic = p["mc"], p["e"], p["b"], p["Ic"]
    h, a, g1, g2 = q
    hd, ad, g1d, g2d = qd
    Jc = Ic + mc * e**2
    # unknowns (h'', a'', g1'', g2''); rows: Eq. (8), (9), (10), (11)
    A = np.array([
        [m + 2 * mc, 0.0, -mc * e * np.cos(g1), mc * e * np.cos(g2)],
        [0.0, I + 2 * mc * b**2, mc * e * b * np.cos(g1 - a), mc * e * b * np.cos(g2 - a)],
        [-mc * e * np.cos(g1), mc * e * b * np.cos(g1 - a), Jc, 0.0],
        [mc * e * np.cos(g2), mc * e * b * np.cos(g2 - a), 0.0, Jc],
    ])
    rhs = np.array([
        force_h - ch * hd - kh * h + mc * e * (-g1d**2 * np.sin(g1) + g2d**2 * np.sin(g2)),
        moment - (M1 + M2) - ca_ * ad - ka * a
        + mc * e * b * (g1d**2 * np.sin(g1 - a) + g2d**2 * np.sin(g2 - a))
        - mc * e * G * (np.cos(g1) - np.cos(g2)),  # reaction of the compensation, Eq. (7)
        M1 - mc * e * b * ad**2 * np.sin(g1 - a),
        M2 - mc * e * b * ad**2 * np.sin(g2 - a),
    ])
    return np.linalg.solve(A, rhs)


@pytest.fixture(scope="module")
def damped_example(example):
    section = dataclasses.replace(example.section, damping_ratio_vertical=0.03,
                                  damping_ratio_torsional=0.02)
    era = dataclasses.replace(example.dampers["era"], arm_inertia=40.0)  # I_c ≠ 0 too
    return dataclasses.replace(example, section=section, dampers={"era": era})


def test_era_lagrangian_equals_eqs_8_to_11(damped_example):
    model = ersa.build_model(damped_example, "era", aerodynamics=False)
    s, era = damped_example.section, damped_example.dampers["era"]
    p = dict(m=s.mass, I=s.inertia, kh=s.stiffness_vertical, ka=s.stiffness_torsional,
             ch=s.damping_vertical, ca=s.damping_torsional, mc=era.mass, e=era.arm_length,
             b=era.eccentricity, Ic=era.arm_inertia)
    assert p["ch"] > 0 and p["ca"] > 0
    rng = np.random.default_rng(8)
    for _ in range(150):
        q = rng.uniform([-1, -0.5, -np.pi, -np.pi], [1, 0.5, np.pi, np.pi])
        if rng.random() < 0.3:
            q[3] = q[2]  # synchronised arms too
        qd = rng.normal(0, [0.5, 0.1, 2.0, 2.0])
        M1, M2 = rng.normal(0, 3000, 2)
        x = np.concatenate([q, qd])
        xdot = np.asarray(model.rhs_open(x, [M1, M2], 0.0, 0.0)).ravel()
        expected = paper_era_accelerations(p, q, qd, M1, M2, 0.0, 0.0)
        np.testing.assert_allclose(xdot[:4], qd)
        np.testing.assert_allclose(xdot[4:], expected, rtol=1e-9, atol=1e-9)


def test_aero_forces_enter_as_eq_14_and_19(example):
    """With aerodynamics on, the extra acceleration is that of the RFA forces."""
    model_air = ersa.build_model(example, "none")
    s, rfa, rho = example.section, example.aero, example.air.density
    b, v = s.half_width, 38.0
    rng = np.random.default_rng(3)
    for _ in range(20):
        h, a, hd, ad = rng.normal(0, [0.3, 0.02, 0.2, 0.01])
        lag = rng.normal(0, 0.01, 2)
        x = np.array([h, a, hd, ad, *lag])
        xdot = np.asarray(model_air.rhs(x, 0.0, v)).ravel()
        td = rfa.time_domain(v, b)
        xs, xs_dot = np.array([h / b, a]), np.array([hd / b, ad])
        # Eq. (19) with the A2 term moved left: (M_s - pi rho v^2 b^2 S A2 b^2/v^2 S) q'' = F
        S = np.diag([1 / b, 1.0])
        qx_no_a2 = td["K"] @ xs + td["C"] @ xs_dot + td["D"] @ lag
        force = np.pi * rho * v**2 * b**2 * S @ qx_no_a2
        force -= [s.stiffness_vertical * h, s.stiffness_torsional * a]
        mass = np.diag([s.mass, s.inertia]) - np.pi * rho * v**2 * b**2 * S @ td["M"] @ S
        np.testing.assert_allclose(xdot[2:4], np.linalg.solve(mass, force), rtol=1e-10)
        np.testing.assert_allclose(xdot[4:], td["lag_rate"] @ lag + td["E"] @ xs_dot,
                                   rtol=1e-10)


def test_rmd_and_memd_follow_eqs_27_and_28(example):
    s = example.section
    rmd, memd = example.dampers["rmd"], example.dampers["memd"]
    rng = np.random.default_rng(27)
    m_rmd = ersa.build_model(example, "rmd", aerodynamics=False)
    m_memd = ersa.build_model(example, "memd", aerodynamics=False)
    for _ in range(50):
        h, a, g, hd, ad, gd = rng.normal(0, [0.3, 0.05, 1.0, 0.2, 0.02, 1.0])
        xdot = np.asarray(m_rmd.rhs(np.array([h, a, g, hd, ad, gd]), 0, 0)).ravel()
        mc = rmd.rotor_inertia * 130.0 * ad  # M_c = 130 I_c alpha_dot
        np.testing.assert_allclose(xdot[3:], [-s.stiffness_vertical * h / (s.mass + rmd.mass),
                                              (-s.stiffness_torsional * a - mc) / s.inertia,
                                              130.0 * ad], rtol=1e-10)
        xdot = np.asarray(m_memd.rhs(np.array([h, a, hd, ad]), 0, 0)).ravel()
        u = -7.0 * a - 104.0 * ad
        moment = memd.mass * G * u * np.cos(a)  # Eq. (28), m_c g u, before linearisation
        np.testing.assert_allclose(xdot[2:], [-s.stiffness_vertical * h / (s.mass + memd.mass),
                                              (-s.stiffness_torsional * a + moment)
                                              / (s.inertia + memd.inertia)], rtol=1e-10)


def paper_eq12_torques(section, era, x):
    """M_c1, M_c2 of Eq. (12) (the gain blended by the arm angle), typed from the paper."""
    J = section.inertia + 2 * era.mass * era.eccentricity**2
    Jc = era.mass * era.arm_length**2
    tau, beta = np.sqrt(J / section.stiffness_torsional), np.sqrt(J / (2 * Jc))
    K1, K2 = np.array(era.controller.K1), np.array(era.controller.K2)
    torques = []
    for arm in (2, 3):
        g = x[arm]
        z = np.array([beta * x[1], beta * tau * x[5], g, tau * x[4 + arm]])
        gain = (1 + np.cos(g)) * K1 + (1 - np.cos(g)) * K2
        torques.append(section.stiffness_torsional * Jc / (2 * J) * gain @ z)
    return torques


def test_era_control_law_is_eq_12(example):
    model = ersa.build_model(example, "era")
    era, s = example.dampers["era"], example.section
    rng = np.random.default_rng(12)
    for _ in range(20):
        x = np.zeros(model.n_states)
        x[:8] = rng.normal(0, [0.1, 0.05, 1.5, 1.5, 0.1, 0.03, 1.0, 1.0])
        u = np.asarray(model.control(x)).ravel()
        assert u == pytest.approx(paper_eq12_torques(s, era, x), rel=1e-12)


def paper_closed_loop_poles(section, era):
    """Eigenvalues of Eqs. (8)–(12) in still air, linearised at rest by central
    differences of the equations typed in this file (not ersa's CasADi Jacobian)."""
    p = dict(m=section.mass, I=section.inertia, kh=section.stiffness_vertical,
             ka=section.stiffness_torsional, ch=section.damping_vertical,
             ca=section.damping_torsional, mc=era.mass, e=era.arm_length,
             b=era.eccentricity, Ic=era.arm_inertia)

    def f(x):
        M1, M2 = paper_eq12_torques(section, era, x)
        return np.concatenate([x[4:], paper_era_accelerations(p, x[:4], x[4:], M1, M2,
                                                              0.0, 0.0)])
    return np.linalg.eigvals(central_jacobian(f, np.zeros(8)))


def _by_frequency(z: complex) -> tuple[float, float]:
    return round(z.imag, 6), z.real


def test_printed_eq2_coordinates_would_destabilise_the_papers_gains(example):
    """docs/theory.md §10.1: the coordinates printed under Eq. (2) reverse each arm, which
    is the same as e_c → −e_c (the compensation then still cancels gravity). With them the
    paper's gains make the deck unstable; with Eqs. (7)–(11) they do not. The reference
    is the paper's equations typed here, in still air; with wind, ersa's model."""
    from ersa.flutter.statespace import state_matrices

    era = example.dampers["era"]
    printed_arms = dataclasses.replace(era, arm_length=-era.arm_length)
    for arms, unstable in ((printed_arms, True), (era, False)):
        reference = paper_closed_loop_poles(example.section, arms)
        A = state_matrices(ersa.build_model(example, arms, aerodynamics=False), 0.0)[0]
        poles = np.linalg.eigvals(A)
        np.testing.assert_allclose(sorted(poles, key=_by_frequency),
                                   sorted(reference, key=_by_frequency), rtol=1e-7, atol=1e-8)
        growth = np.max(reference.real)
        # measured: +0.115 1/s with the printed arms, -0.0021 1/s (the heave mode) without
        assert (growth > 0.05) if unstable else (growth < -1e-3)
    for v in (5.0, 20.0, 35.0):  # and the wind does not rescue the printed arms
        printed = np.linalg.eigvals(state_matrices(ersa.build_model(example, printed_arms),
                                                   v)[0])
        assert np.max(printed.real) > 0.05  # measured about 0.11 1/s at every speed
        right = np.linalg.eigvals(state_matrices(ersa.build_model(example, era), v)[0])
        assert np.max(right.real) < 0


def test_fold_constant_entries_folds_identities_and_keeps_what_varies():
    """The identities the energies leave (e²(sin²γ + cos²γ), b cos α − b cos α) become
    their constants, what varies stays symbolic, and the sample points cover several turns
    of every symbol (uniform on ±4π, the seed's own stream, numpy.random not needed)."""
    import casadi as ca

    from ersa.models.lagrange import _scattered_points, fold_constant_entries

    g, a = ca.SX.sym("g"), ca.SX.sym("a")
    e, b = 0.7, 12.3
    matrix = ca.vertcat(ca.horzcat(e**2 * (ca.sin(g) ** 2 + ca.cos(g) ** 2), ca.sin(g)),
                        ca.horzcat(b * ca.cos(a) - b * ca.cos(a), a * g))
    folded = fold_constant_entries(matrix, ca.vertcat(g, a))
    check = ca.Function("check", [g, a], [folded])
    for point in ((0.3, -1.1), (2.0, 5.0)):
        value = np.array(check(*point))
        np.testing.assert_allclose(value, [[e**2, np.sin(point[0])],
                                           [0.0, point[0] * point[1]]], rtol=1e-14, atol=1e-15)
    assert ca.depends_on(folded[1, 1], g) and ca.depends_on(folded[0, 1], g)
    assert not ca.depends_on(folded[0, 0], ca.vertcat(g, a)) and folded[1, 0].is_zero()
    points = _scattered_points((4000, 3), 0, 4 * np.pi)
    assert np.all(np.abs(points) <= 4 * np.pi)
    # uniform: mean 0 and variance (8π)²/12, each column, and the columns uncorrelated
    np.testing.assert_allclose(points.mean(axis=0), 0.0, atol=0.4)
    np.testing.assert_allclose(points.var(axis=0), (8 * np.pi) ** 2 / 12, rtol=0.06)
    assert np.max(np.abs(np.corrcoef(points.T) - np.eye(3))) < 0.06
    assert not np.array_equal(points, _scattered_points((4000, 3), 1, 4 * np.pi))
    np.testing.assert_array_equal(points, _scattered_points((4000, 3), 0, 4 * np.pi))
