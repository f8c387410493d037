"""``companion mcap FLIGHT``: the companion's flight log, and the firmware's own log aligned to
it, as one MCAP file that Foxglove and PlotJuggler open directly.

One channel per concept, JSON messages with a JSON Schema (MCAP's ``json`` message encoding,
``jsonschema`` schema encoding: what Foxglove reads without plugins), every field named with its
frame and unit as in the flight log. Stamps (``log_time``, ns) are the autopilot's boot clock,
the flight log's ``t_ap_s``; the firmware's signals are shifted by the measured clock offset
(:func:`companion.fwlog.align_clocks`) so both sit on one time axis.

Topics: ``/companion/estimate``, ``/companion/reference``, ``/companion/command``,
``/companion/coupling``, ``/companion/torque_path``, ``/companion/loop``, ``/arm/joints``, and
``/firmware/<signal>`` for each signal of :mod:`companion.fwlog.types`.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from companion.flight_log import read_flight_log

#: topic -> field -> the flight-log columns it is made of (one column: a number; several: an array)
TOPICS: dict[str, dict[str, tuple[str, ...]]] = {
    "/companion/estimate": {
        "pos_ned_m": ("x_m", "y_m", "z_m"), "vel_ned_m_s": ("vx_m_s", "vy_m_s", "vz_m_s"),
        "rpy_rad": ("roll_rad", "pitch_rad", "yaw_rad"),
        "rates_frd_rad_s": ("p_frd_rad_s", "q_frd_rad_s", "r_frd_rad_s")},
    "/companion/reference": {
        "pos_ned_m": ("ref_x_m", "ref_y_m", "ref_z_m"), "rpy_desired_rad": ("roll_d_rad", "pitch_d_rad", "yaw_d_rad")},
    "/companion/command": {
        "thrust_n": ("thrust_n",), "thrust_norm": ("thrust_norm",), "hover_norm": ("hover_norm",),
        "torque_frd_nm": ("tau_x_nm", "tau_y_nm", "tau_z_nm"),
        "torque_asked_frd_nm": ("tau_ask_x_nm", "tau_ask_y_nm", "tau_ask_z_nm"),
        "rates_sp_frd_rad_s": ("p_sp_rad_s", "q_sp_rad_s", "r_sp_rad_s"), "saturation": ("saturation",)},
    "/companion/coupling": {
        "tau_dis_frd_nm": ("tau_dis_x_nm", "tau_dis_y_nm", "tau_dis_z_nm"),
        "nn_output": ("nn_x", "nn_y", "nn_z", "nn_phi", "nn_theta", "nn_psi"), "nn_weight_norm": ("nn_weight_norm",)},
    "/companion/torque_path": {
        "gain": ("tq_gain_x", "tq_gain_y", "tq_gain_z"), "torque_realised_frd_nm": ("tq_real_x_nm", "tq_real_y_nm", "tq_real_z_nm")},
    "/companion/loop": {"t_mission_s": ("t_mission_s",), "period_ms": ("period_ms",), "compute_ms": ("compute_ms",)},
    "/arm/joints": {"q_rad": ("q1_rad", "q2_rad", "q3_rad", "q4_rad"),
                    "q_goal_rad": ("q1_goal_rad", "q2_goal_rad", "q3_goal_rad", "q4_goal_rad")},
}
TEXT_FIELDS = {"/companion/loop": ("phase", "controller")}


def _schema(title: str, fields: dict[str, int], text: tuple[str, ...] = ()) -> bytes:
    props: dict = {}
    for name, n in fields.items():
        props[name] = {"type": "number"} if n == 1 else {"type": "array", "items": {"type": "number"},
                                                         "minItems": n, "maxItems": n}
    for name in text:
        props[name] = {"type": "string"}
    return json.dumps({"title": title, "type": "object", "properties": props}).encode()


def _num(x: float) -> float | None:
    return None if not np.isfinite(x) else float(x)


def write_mcap(log_path: Path, out: Path, firmware_log: Path | None = None) -> dict:
    """Write ``out``; returns {topic: messages written} and the clock alignment used (or None).
    Raises :class:`companion.fwlog.FirmwareLogError` on a firmware log it cannot read, before
    writing anything."""
    from mcap.writer import CompressionType, Writer

    cols, meta = read_flight_log(log_path)
    fw = align = None
    if firmware_log is not None:
        from companion.fwlog import align_clocks, read_firmware_log

        fw = read_firmware_log(firmware_log)
        align = align_clocks(cols["t_ap_s"], cols["roll_rad"], cols["pitch_rad"], fw)
    t_ns = np.round(cols["t_ap_s"] * 1e9).astype(np.int64)
    counts: dict[str, int] = {}
    tmp = out.with_name(out.name + ".part")  # a half-written file never carries the final name
    with open(tmp, "wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD)
        w.start(profile="", library="aerial-manipulator-companion")
        meta_json = {k: json.dumps(v) if not isinstance(v, str) else v for k, v in meta.items()}
        w.add_metadata("companion.flight", meta_json)
        for topic, fields in TOPICS.items():
            present = {k: c for k, c in fields.items() if all(x in cols for x in c)}
            text = tuple(x for x in TEXT_FIELDS.get(topic, ()) if x in cols)
            sid = w.register_schema(name=topic.strip("/").replace("/", "."), encoding="jsonschema",
                                    data=_schema(topic, {k: len(c) for k, c in present.items()}, text))
            cid = w.register_channel(topic=topic, message_encoding="json", schema_id=sid)
            arrays = {k: np.stack([cols[x] for x in c], axis=1) for k, c in present.items()}
            for i in range(t_ns.size):
                msg = {k: (_num(a[i, 0]) if a.shape[1] == 1 else [_num(v) for v in a[i]]) for k, a in arrays.items()}
                for x in text:
                    msg[x] = str(cols[x][i])
                w.add_message(channel_id=cid, log_time=int(t_ns[i]), publish_time=int(t_ns[i]),
                              data=json.dumps(msg).encode())
            counts[topic] = int(t_ns.size)
        if fw is not None:
            off = align.offset_s
            for name, sig in fw.signals.items():
                topic = f"/firmware/{name}"
                labels = sig.labels or tuple(f"c{j}" for j in range(sig.values.shape[1]))
                sid = w.register_schema(name=f"firmware.{name}", encoding="jsonschema",
                                        data=_schema(f"{topic} ({sig.unit}; {sig.source})", dict.fromkeys(labels, 1)))
                cid = w.register_channel(topic=topic, message_encoding="json", schema_id=sid,
                                         metadata={"unit": sig.unit, "source": sig.source, "firmware": fw.firmware})
                ts = np.round((sig.t_boot_s + off) * 1e9).astype(np.int64)
                keep = ts >= 0
                for i in np.flatnonzero(keep):
                    msg = {lab: _num(sig.values[i, j]) for j, lab in enumerate(labels)}
                    w.add_message(channel_id=cid, log_time=int(ts[i]), publish_time=int(ts[i]),
                                  data=json.dumps(msg).encode())
                counts[topic] = int(keep.sum())
            w.add_metadata("firmware.clock", {k: str(v) for k, v in align.as_dict().items()})
        w.finish()
    tmp.replace(out)
    return {"messages": counts, "clock": align.as_dict() if align is not None else None}
