"""The MAVLink parameter protocol of the emulated autopilots (PARAM_REQUEST_LIST / _READ /
PARAM_SET -> PARAM_VALUE), as functions of the parameter store: no state of their own.

PX4 puts an INT32 parameter's bits in the float field bytewise
(``MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE``); ArduPilot casts the value to float. A read
of an unknown name or index, or a refused set, gives an error text for the caller to report
(STATUSTEXT) and, for a refused set, the unchanged value, as PX4 replies.
"""

from __future__ import annotations

import struct

from pymavlink.dialects.v20 import common as mavlink

from sim_bridge.autopilot.params import ParamError, ParamStore


def _name(msg) -> str:
    p = msg.param_id
    return p.rstrip("\x00") if isinstance(p, str) else p.decode().rstrip("\x00")


def param_value(mav, params: ParamStore, name: str, bytewise: bool):
    """The PARAM_VALUE message of ``name``."""
    d = params.defs[name]
    v = params[name]
    if bytewise and d.ptype == mavlink.MAV_PARAM_TYPE_INT32:
        v = struct.unpack("<f", struct.pack("<i", int(v)))[0]
    return mav.param_value_encode(name.encode(), v, d.ptype, len(params.names), params.index(name))


def param_read(mav, params: ParamStore, msg, bytewise: bool) -> tuple[list, str | None]:
    """PARAM_REQUEST_READ -> (replies, error text or None)."""
    name = _name(msg)
    if msg.param_index >= 0:
        if msg.param_index >= len(params.names):
            return [], f"param index {msg.param_index} out of range"
        name = params.names[msg.param_index]
    if name not in params.defs:
        return [], f"unknown parameter {name}"
    return [param_value(mav, params, name, bytewise)], None


def param_set(mav, params: ParamStore, msg, bytewise: bool) -> tuple[list, str | None]:
    """PARAM_SET -> (replies, error text or None); the store is changed on success."""
    name = _name(msg)
    value = float(msg.param_value)
    d = params.defs.get(name)
    if bytewise and d is not None and d.ptype == mavlink.MAV_PARAM_TYPE_INT32:
        value = float(struct.unpack("<i", struct.pack("<f", value))[0])
    try:
        params.set(name, value)
    except ParamError as exc:
        return ([param_value(mav, params, name, bytewise)] if name in params.defs else []), str(exc)
    return [param_value(mav, params, name, bytewise)], None
