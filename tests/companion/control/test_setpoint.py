"""The companion's torque -> setpoint mapping against the emulated autopilot's own loops
(sim_bridge.autopilot.inner_loop, written separately): the torque the autopilot then applies
is the torque the controller wanted."""

import numpy as np
from numpy.testing import assert_allclose

from companion.control.setpoint import RateLoopModel, attitude_for_rates, torque_authority_frd_nm
from sim_bridge.autopilot.inner_loop import (
    Allocator,
    InnerGains,
    attitude_to_rates,
    rate_control,
    rate_memory,
)
from sim_bridge.plant.rotors import rotor_geometry


def _gains():
    return InnerGains(att_p=np.array([4.0, 4.0, 2.8]), rate_p=np.array([0.15, 0.15, 0.2]),
                      rate_i=np.array([0.2, 0.2, 0.1]), rate_d=np.zeros(3), rate_k=np.ones(3),
                      int_lim=np.array([0.3, 0.3, 0.3]), rate_max_rad_s=np.radians([220.0, 220.0, 200.0]))


def test_torque_authority_matches_the_autopilot_allocator(hexa_vehicle):
    alloc = Allocator.for_rotors(rotor_geometry(hexa_vehicle.rotors))
    assert_allclose(torque_authority_frd_nm(hexa_vehicle.rotors), alloc.max_torque_frd_nm, rtol=1e-12)


def test_inverse_rate_pid_delivers_the_wanted_torque_over_time(hexa_vehicle):
    g = _gains()
    alloc = Allocator.for_rotors(rotor_geometry(hexa_vehicle.rotors))
    model = RateLoopModel(g.rate_p, g.rate_i, g.rate_k, g.int_lim, torque_authority_frd_nm(hexa_vehicle.rotors),
                          g.rate_max_rad_s)
    rng = np.random.default_rng(0)
    integ, mem = np.zeros(3), rate_memory()
    dt = 0.004
    for k in range(500):  # 2 s of a varying torque demand, a steady part included
        w = rng.normal(0, 0.2, 3)
        tau = np.array([0.15, -0.1, 0.02]) + 0.05 * np.sin(0.01 * k) * np.ones(3)
        w_sp, integ = model.rates_for_torque(w, tau, integ, dt)
        mem = type(mem)(mem.i_rate, w.copy())  # D is zero here; keep the derivative quiet
        torque_norm, mem = rate_control(w_sp, w, g, mem, dt)
        _, torque = alloc.physical(0.5, torque_norm)
        assert_allclose(torque, tau, atol=1e-9)  # every cycle, not on average


def test_attitude_setpoint_gives_the_wanted_rates():
    g = _gains()
    rng = np.random.default_rng(1)
    for _ in range(100):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        w_sp = rng.normal(0, 1.0, 3)
        q_sp = attitude_for_rates(q, w_sp, g.att_p)
        assert_allclose(attitude_to_rates(q_sp, q, g), w_sp, atol=1e-9)
