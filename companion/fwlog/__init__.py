"""The firmware's own flight log (PX4 ULog, ArduPilot dataflash), read into named signals on
the autopilot's boot clock and aligned with the companion's flight log."""

from __future__ import annotations

from pathlib import Path

from companion.fwlog.align import ClockAlignment, align_clocks
from companion.fwlog.types import FirmwareLog, FirmwareLogError, Signal

__all__ = ["ClockAlignment", "FirmwareLog", "FirmwareLogError", "Signal", "align_clocks", "find_firmware_log",
           "read_firmware_log"]

SUFFIXES = {".ulg": "px4", ".bin": "ardupilot"}


def read_firmware_log(path: str | Path) -> FirmwareLog:
    """A ``.ulg`` (PX4) or ``.BIN`` (ArduPilot) file; :class:`FirmwareLogError` on anything else."""
    path = Path(path)
    if not path.is_file():
        raise FirmwareLogError(f"{path}: no such file")
    kind = SUFFIXES.get(path.suffix.lower())
    if kind == "px4":
        from companion.fwlog.ulog import read_ulog

        return read_ulog(path)
    if kind == "ardupilot":
        from companion.fwlog.dataflash import read_dataflash

        return read_dataflash(path)
    raise FirmwareLogError(f"{path}: not a firmware log (expected .ulg for PX4 or .BIN for ArduPilot)")


def find_firmware_log(flight_dir: str | Path) -> Path | None:
    """The firmware log of a flight folder: ``firmware_log/`` in it or beside it (where
    ``sim-bridge firmware-flight`` puts it); the newest if there are several; None if none."""
    d = Path(flight_dir)
    found = []
    for cand in (d / "firmware_log", d.parent / "firmware_log"):
        if cand.is_dir():
            found += [p for p in cand.iterdir() if p.suffix.lower() in SUFFIXES and p.is_file()]
        if found:
            break
    return max(found, key=lambda p: p.stat().st_mtime) if found else None
