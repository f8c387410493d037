"""Controller building blocks against independent computations."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from aerial_common.frames import R_frd2ned
from aerial_common.yamlio import ConfigError
from companion.control.config import load_controller_params, parse_controller_params
from companion.control.rbfnn import RbfLayout, rbf_basis, rbf_output, rbf_update
from companion.control.shaping import thrust_and_tilt

ROOT = __import__("pathlib").Path(__file__).resolve().parents[3]


def test_thrust_and_tilt_inverts_the_papers_force_map():
    rng = np.random.default_rng(0)
    for _ in range(200):
        phi, theta, psi = rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), rng.uniform(-3, 3)
        T = rng.uniform(5, 60)
        # paper equation pos_att_transform == thrust along -z body, rotated to NED
        u = -T * R_frd2ned(np.array([phi, theta, psi]))[:, 2]
        T2, phi2, theta2 = thrust_and_tilt(u, psi, max_tilt_rad=1.0)
        assert_allclose([T2, phi2, theta2], [T, phi, theta], atol=1e-9)


def test_rbf_basis_against_direct_formula_and_gradient_sign():
    lay = RbfLayout.grid(3, 2, 0.7)
    X = np.array([[0.2, -0.4], [1.0, 0.5]])
    S = rbf_basis(lay, X)
    for c in range(2):
        for j, C in enumerate(lay.centres):
            assert_allclose(S[c, j], math.exp(-np.sum((X[c] - C) ** 2) / 0.49))
    # OGD reduces the squared approximation error for a fixed target
    W = np.zeros_like(S)
    target = np.array([1.5, -0.7])
    for _ in range(3000):
        E = target - rbf_output(W, S)
        W = rbf_update(W, S, E, np.array([0.5, 0.5]), 0.01, np.array([1e9, 1e9]))
    assert np.all(np.abs(target - rbf_output(W, S)) < 0.2 * np.abs(target))


@pytest.mark.parametrize("nodes, dim", [(11, 2), (4, 3), (5, 1)])
def test_the_factored_grid_basis_equals_the_gaussians_of_the_centres(nodes, dim):
    """rbf_basis factors a grid's Gaussians per input; against exp(-|x - c|^2 / b^2) over the
    same centres with the grid forgotten (the direct sum), inside and outside [-1, 1]."""
    grid = RbfLayout.grid(nodes, dim, 0.8)
    plain = RbfLayout(grid.centres, grid.width)
    X = np.random.default_rng(2).uniform(-1.5, 1.5, size=(6, dim))
    direct = np.exp(-((X[:, None, :] - grid.centres[None]) ** 2).sum(axis=2) / 0.64)
    assert_allclose(rbf_basis(grid, X), direct, rtol=1e-13, atol=1e-300)
    assert_allclose(rbf_basis(plain, X), direct, rtol=1e-13, atol=1e-300)


def test_weight_projection_bounds_the_norm_under_any_error():
    lay = RbfLayout.grid(5, 2, 1.0)
    rng = np.random.default_rng(1)
    W = np.zeros((6, lay.nodes))
    w_max = np.full(6, 0.8)
    for _ in range(500):
        S = rbf_basis(lay, rng.uniform(-1, 1, size=(6, 2)))
        W = rbf_update(W, S, rng.normal(0, 100, size=6), np.full(6, 1.0), 0.01, w_max)
        assert np.all(np.linalg.norm(W, axis=1) <= w_max + 1e-12)


def test_controller_files_load_with_the_papers_gains():
    a = load_controller_params(ROOT / "configs/controllers/annb.yaml")
    assert_allclose(a.k_pos, [2.0, 2.0, 2.5])
    assert_allclose(a.k_rate, [2.5, 2.5, 3.56])
    assert_allclose(a.eta, [0.006, 0.006, 0.04, 0.03, 0.03, 0.03])
    p = load_controller_params(ROOT / "configs/controllers/pid.yaml")
    assert_allclose(p.kd_vel, [1.0, 1.0, 1.0])
    assert_allclose(p.kd_rate, [0.03, 0.03, 0.02])
    assert p.coupling_model == "none"
    assert load_controller_params(ROOT / "configs/controllers/pid_ff.yaml").coupling_model == "paper"


def test_bad_controller_file_names_key_and_line():
    text = (ROOT / "configs/controllers/annb.yaml").read_text().replace("k8: 2.5", "k8: -2.5")
    with pytest.raises(ConfigError) as ei:
        parse_controller_params(text, "bad.yaml")
    assert "gains.k8" in str(ei.value) and "bad.yaml" in str(ei.value) and "> 0" in str(ei.value)


def test_unfiltered_pid_derivative_chatters_filtered_does_not():
    """Design note 9: the paper's D gains unfiltered at 1 kHz form an algebraic loop. With
    the velocity-loop output an acceleration its gain is kd = 1.0: marginal, a sustained
    alternation of the command at half the loop rate (paper error 9 of docs/model.md says it diverges; with a
    gain of exactly 1 here it neither grows nor decays)."""
    import dataclasses as dc

    from companion.control.types import ControllerFault
    from sim_bridge.scenario.config import load_scenario
    from sim_bridge.scenario.runner import run_closed_loop

    sc = load_scenario(ROOT / "configs/scenarios/paper_sim.yaml")
    p = sc.controllers["pid"]
    sc.controllers["raw_d"] = dc.replace(p, vel_d_cutoff_hz=0.0, rate_d_cutoff_hz=0.0)
    ok = run_closed_loop(sc, "pid", progress=False, duration_s=3.0)
    try:
        bad = run_closed_loop(sc, "raw_d", progress=False, duration_s=3.0)
    except (ControllerFault, ValueError):
        return  # diverged outright: caught
    chatter = lambda r: np.std(np.diff(r.log["torque_frd_nm"][100:, :2], axis=0))  # noqa: E731
    assert chatter(bad) > 100 * chatter(ok)
    assert np.std(np.diff(bad.log["thrust_n"][100:, 0])) > 10 * np.std(np.diff(ok.log["thrust_n"][100:, 0]))


def _second_order_exact(wn: float, zeta: float, x0: float, dx0: float, x_d: float, t: float) -> tuple[float, float]:
    """x'' = wn^2 (x_d - x) - 2 zeta wn x' from (x0, dx0) after t, by the matrix exponential."""
    from scipy.linalg import expm

    A = np.array([[0.0, 1.0], [-wn * wn, -2.0 * zeta * wn]])
    e = expm(A * t) @ np.array([x0 - x_d, dx0])
    return float(e[0] + x_d), float(e[1])


@pytest.mark.parametrize("dt_s", [0.004, 0.016, 0.064, 0.1])
def test_command_filter_stays_on_the_exact_solution_across_a_long_gap(dt_s):
    """A cycle that comes late (a scheduling stall) integrates the filter over the whole gap:
    the result must stay near the continuous filter's exact response. One explicit step at
    64 ms threw x_c 6.5x past its input (wn dt = 2.6)."""
    from companion.control.shaping import CommandFilterParams, command_filter_step

    p = CommandFilterParams(40.0, 1.0)
    x, dx, ddx = command_filter_step(p, np.array([0.0]), np.array([0.5]), np.array([0.1]), dt_s)
    x_ex, dx_ex = _second_order_exact(40.0, 1.0, 0.0, 0.5, 0.1, dt_s)
    scale = 0.1 + 0.5 / 40.0  # |x_d - x0| + |dx0| / wn
    # a first-order method on steps of 0.25 / wn: within 6 % of the response's scale (the old
    # single step: 3.4 scales off at 64 ms)
    assert abs(x[0] - x_ex) < 0.06 * scale, (x, x_ex)
    assert abs(dx[0] - dx_ex) < 0.06 * scale * 40.0, (dx, dx_ex)
    assert_allclose(ddx[0], (dx[0] - 0.5) / dt_s)  # the mean acceleration over the step
    # a critically damped filter from rest never passes its input
    x2, _, _ = command_filter_step(p, np.array([0.0]), np.array([0.0]), np.array([1.0]), dt_s)
    assert 0.0 < x2[0] <= 1.0
