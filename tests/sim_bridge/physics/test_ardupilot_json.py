"""The ArduPilot JSON backend's wire format, without sockets."""

import json
import math

import numpy as np

from sim_bridge.physics.ardupilot_json import encode_state


def test_the_json_reply_line_is_what_json_writes_for_any_value():
    """encode_state formats the reply by hand; against json.dumps of the same document (the
    format SITL's parser reads), for ordinary, tiny, huge and negative-zero floats, and for
    non-finite values, which take json.dumps's own spelling."""
    rng = np.random.default_rng(4)
    cases = [rng.normal(size=17) * 10.0 ** rng.integers(-300, 300, size=17) for _ in range(200)]
    cases += [np.array([0.0] * 16 + [-0.0]), np.array([1.0] * 16 + [math.nan]), np.array([math.inf] * 17)]
    for k, v in enumerate(cases):
        t, gyro, acc, pos, vel, quat = 1.0 + k * 0.000833, v[1:4], v[4:7], v[7:10], v[10:13], v[13:17]
        doc = {"timestamp": round(float(t), 9), "imu": {"gyro": gyro.tolist(), "accel_body": acc.tolist()},
               "position": pos.tolist(), "velocity": vel.tolist(), "quaternion": quat.tolist()}
        want = "\n" + json.dumps(doc, separators=(",", ":")) + "\n"
        got = encode_state(t, gyro, acc, pos, vel, quat).decode("ascii")
        assert got == want
