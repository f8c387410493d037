"""The command-line door to the model, run as a real subprocess."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from numpy.testing import assert_allclose

from tests.companion.model import reference_newton_euler as ref


def run(args, stdin=None):
    return subprocess.run(
        [sys.executable, "-m", "companion.cli", *args],
        input=stdin, capture_output=True, text=True, timeout=60,
    )


def state(**over):
    s = {"rpy": [0.1, -0.2, 0.5], "v_b": [1.0, 0.0, -0.5], "w_b": [0.2, -0.1, 0.3],
         "a_b": [0.5, 0.2, -1.0], "dw_b": [1.0, -2.0, 0.5], "q": [0.3, 0.5, -1.2, 0.4],
         "dq": [0.8, -0.6, 0.4, 1.0], "ddq": [2.0, -3.0, 1.0, 0.5]}
    s.update(over)
    return s


def test_wrench_cli_answers_with_both_forms(tmp_path, hexa_path, hexa_vehicle):
    states = [state(), state(q=[0, 0, -math.pi / 2, 0], dq=[0] * 4, ddq=[0] * 4,
                             rpy=[0, 0, 0], w_b=[0] * 3, a_b=[0] * 3, dw_b=[0] * 3)]
    f = tmp_path / "states.json"
    f.write_text(json.dumps(states))
    r = run(["model", "wrench", "--vehicle", str(hexa_path), "--states", str(f)])
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert len(out) == 2
    for s, o in zip(states, out):
        F, tau = ref.coupling_wrench(hexa_vehicle, s["rpy"], s["v_b"], s["w_b"], s["a_b"],
                                     s["dw_b"], s["q"], s["dq"], s["ddq"])
        assert_allclose(o["exact"]["F_dis_ned"], F, atol=1e-9)
        assert_allclose(o["exact"]["tau_dis_body"], tau, atol=1e-9)
        assert len(o["paper"]["F_dis_ned"]) == 3 and len(o["paper"]["tau_dis_body"]) == 3
    # second state is a still arm: both forms agree
    assert_allclose(out[1]["paper"]["tau_dis_body"], out[1]["exact"]["tau_dis_body"], atol=1e-9)


@pytest.mark.parametrize(
    "states,fragment",
    [
        ([state(), state(q=[0.1, 0.2, 0.3])], "state 1, key 'q': expected 4 numbers, got 3"),
        ([{k: v for k, v in state().items() if k != "dw_b"}], "state 0, key 'dw_b': missing"),
        ([state(a_b=[0, "x", 0])], "state 0, key 'a_b'[1]: expected a number"),
        ([state(), state(), state(w_b=[0, True, 0])], "state 2, key 'w_b'[1]: expected a number"),
        ([state(extra=1)], "state 0, key 'extra': unknown key"),
        ({"rpy": [0, 0, 0]}, "expected a JSON list"),
        ([[1, 2]], "state 0: expected an object"),
    ],
)
def test_wrench_cli_refuses_bad_states(tmp_path, hexa_path, states, fragment):
    f = tmp_path / "bad.json"
    f.write_text(json.dumps(states))
    r = run(["model", "wrench", "--vehicle", str(hexa_path), "--states", str(f)])
    assert r.returncode == 2
    assert fragment in r.stderr
    assert r.stdout == ""


def test_wrench_cli_refuses_non_json_and_bad_vehicle(tmp_path, hexa_path):
    r = run(["model", "wrench", "--vehicle", str(hexa_path), "--states", "-"], stdin="[{,")
    assert r.returncode == 2 and "not valid JSON" in r.stderr
    bad = tmp_path / "v.yaml"
    bad.write_text(hexa_path.read_text().replace("mass_kg: 2.65", "mass_kg: -1"))
    r = run(["model", "wrench", "--vehicle", str(bad), "--states", "-"], stdin="[]")
    assert r.returncode == 2 and "uav.mass_kg" in r.stderr and "must be > 0" in r.stderr


def test_trajectory_cli_prints_paper_trajectory(hexa_path):
    r = run(["model", "trajectory", "--vehicle", str(hexa_path), "--start", "9", "--end", "12",
             "--step", "1"])
    assert r.returncode == 0, r.stderr
    rows = [ln.split() for ln in r.stdout.splitlines() if not ln.startswith("#")]
    assert [float(x[0]) for x in rows] == [9.0, 10.0, 11.0, 12.0]
    # q1 at t = 11 s is pi/3 sin(pi/10)
    assert float(rows[2][1]) == pytest.approx(math.pi / 3 * math.sin(math.pi / 10), abs=1e-3)
    # static hover at 9 s: pitch torque from the arm's weight ahead of o
    assert float(rows[0][6]) == pytest.approx(-0.1453, abs=1e-3)
    assert np.isfinite([float(x) for row in rows for x in row if x != "|"]).all()
