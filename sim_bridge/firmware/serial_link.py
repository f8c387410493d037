"""The companion's MAVLink over a serial line to the real firmware, as on the aircraft: a UART
at 921600 baud between the onboard computer and the flight controller's TELEM port. The wire
is a :class:`sim_bridge.serial_pair.SerialPair` (two ptys, a UART's byte timing); the firmware
end is opened by the firmware itself:

* ArduCopter SITL: ``--serial2 uart:PATH:BAUD`` (HAL_SITL's UART device string), with
  ``SERIAL2_PROTOCOL 2`` (MAVLink 2) and ``SERIAL2_BAUD`` to match: TELEM2, where a companion
  goes. SERIAL0 stays the ground station's TCP port (the firmware waits there for a client
  before its loop starts; the bench's ground station is the pilot of
  :mod:`sim_bridge.firmware.pilot`).
* MAVLink 2 signing (ArduCopter): the ground station sends SETUP_SIGNING with the key on
  SERIAL0, as Mission Planner does over USB; ArduPilot then signs on every link and, except on
  channel 0 (its "secure" USB channel), drops unsigned packets (``GCS_Signing.cpp``
  ``accept_unsigned_callback``), so a companion on TELEM2 without the key is not heard.
  ArduPilot refuses SETUP_SIGNING while armed. This PX4 build has no signing.
* PX4 SITL: once it has booted, ``px4-mavlink --instance N start -d PATH -b BAUD -m minimal``
  (the module's own command, through the running daemon), as a TELEM port's rcS line would;
  ``minimal`` streams only what the companion asks for with SET_MESSAGE_INTERVAL, and ``-r``
  caps it at 80 % of the wire.
"""

from __future__ import annotations

import asyncio
from pathlib import Path

from sim_bridge.firmware.sitl import FirmwareError
from sim_bridge.serial_pair import SerialPair

DEFAULT_BAUD = 921600
#: share of the wire PX4's MAVLink may fill (its -r, bytes/s)
PX4_RATE_SHARE = 1.0


class SerialLink:
    """``async with SerialLink(firmware, out, baud) as sl``: the pair is open; nothing is done
    in the constructor."""

    def __init__(self, firmware: str, out: Path, baud: int = DEFAULT_BAUD):
        self.firmware, self.baud = firmware, baud
        self.fc_path, self.companion_path = out / "fc_telem", out / "companion_uart"
        self._pair = SerialPair(self.fc_path, self.companion_path, baud)

    async def __aenter__(self) -> SerialLink:
        await self._pair.__aenter__()
        return self

    async def __aexit__(self, *exc) -> None:
        await self._pair.__aexit__(*exc)

    def stats(self) -> dict:
        return self._pair.stats()

    def companion_url(self) -> str:
        return f"serial:{self.companion_path}:{self.baud}"

    def firmware_args(self) -> tuple[str, ...]:
        return ("--serial2", f"uart:{self.fc_path}:{self.baud}") if self.firmware == "arducopter" else ()

    def param_file(self, out: Path) -> tuple[Path, ...]:
        """ArduCopter's SERIAL2 as MAVLink 2 at the wire's baud (SERIALn_BAUD in kbaud: 921 = 921600)."""
        if self.firmware != "arducopter":
            return ()
        p = out / "serial_link.parm"
        p.write_text(f"SERIAL2_PROTOCOL 2  # MAVLink 2: the companion's UART\nSERIAL2_BAUD {self.baud // 1000}\n")
        return (p,)

    @staticmethod
    def provision_signing(pilot, key: bytes) -> None:
        """The ground station gives the firmware the key (SETUP_SIGNING; the timestamp in 10 us
        units since 2015-01-01, as MAVLink 2 signing counts)."""
        import time

        stamp = int((time.time() - 1420070400) * 1e5)
        pilot.send_setup_signing(key, stamp)

    async def start_on_px4(self, run_dir: Path, instance: int) -> None:
        """PX4's MAVLink instance on the serial device, through its own module command."""
        if self.firmware != "px4":
            return
        argv = [str(run_dir / "bin/px4-mavlink"), "--instance", str(instance), "start", "-d", str(self.fc_path),
                "-b", str(self.baud), "-m", "minimal", "-r", str(int(self.baud / 10 * PX4_RATE_SHARE))]
        p = await asyncio.create_subprocess_exec(*argv, cwd=run_dir, stdout=asyncio.subprocess.PIPE,
                                                 stderr=asyncio.subprocess.STDOUT)
        said, _ = await asyncio.wait_for(p.communicate(), 30.0)
        if p.returncode != 0:
            raise FirmwareError(f"PX4 refused its MAVLink on {self.fc_path}: {said.decode(errors='replace').strip()}")
