"""Start and stop one real firmware SITL process in a fresh run folder.

Facts from the firmware (checked on ArduCopter 4.7.0-dev 90700977c553 and PX4 main
02e73e3b6f48, the builds the tests run):

* ArduCopter: ``arducopter --model JSON:127.0.0.1 --speedup 1 -I N --defaults A,B`` sends servo
  packets to UDP 9002 + 10 N and serves MAVLink SERIAL0 on TCP 5760 + 10 N, one client per port;
  it waits for a client on SERIAL0 before it starts its loop. It keeps parameters in
  ``eeprom.bin`` in its working folder (a fresh folder per run: no parameters carried over) and
  writes dataflash logs to ``logs/`` there. ``--defaults`` takes a comma-separated list of
  parameter files, later files winning.
* PX4: ``px4 -d -i N -w ROOTFS ETC`` with ``PX4_SYS_AUTOSTART`` (10016 = ``none_iris``, no
  simulator of its own) connects ``simulator_mavlink`` to TCP 4560 + N and runs its offboard
  MAVLink link to UDP 14540 + N. ``PX4_PARAM_<NAME>=<value>`` in the environment is applied by
  ``etc/init.d-posix/rcS`` after the airframe file (so it wins over the airframe's defaults).
  Parameters persist in ``ROOTFS/parameters.bson``: a fresh rootfs per run. ULogs land in
  ``ROOTFS/log/``. The start-up script calls the module commands (``px4-param``, ...) as
  programs on PATH, each a link to the ``px4`` binary; a copy of the firmware folder that lost
  its links (they read as small text files naming ``px4``) gets them back in ``RUN/bin``.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import shutil
import socket
from dataclasses import dataclass, field
from pathlib import Path

FIRMWARES = ("arducopter", "px4")
#: PX4 airframe: none_iris (quad X, external simulator); the hexa is set by parameters
PX4_AUTOSTART = 10016


class FirmwareError(RuntimeError):
    """A firmware folder, parameter file or port that cannot be used, named."""


@dataclass(frozen=True)
class FirmwarePorts:
    """Ports of one firmware instance on 127.0.0.1."""

    physics: int  # arducopter: UDP JSON backend; px4: TCP simulator_mavlink
    mavlink: str  # the companion's endpoint (pymavlink form)

    @staticmethod
    def of(firmware: str, instance: int) -> FirmwarePorts:
        if firmware == "arducopter":
            return FirmwarePorts(9002 + 10 * instance, f"tcp:127.0.0.1:{5760 + 10 * instance}")
        return FirmwarePorts(4560 + instance, f"udpin:127.0.0.1:{14540 + instance}")


def find_firmware_dir(explicit: str | Path | None = None) -> Path:
    """The folder holding ``arducopter/arducopter`` and ``px4/bin/px4``: ``explicit``, else
    ``$FIRMWARE_DIR``; raises :class:`FirmwareError` naming what is missing."""
    d = explicit or os.environ.get("FIRMWARE_DIR")
    if not d:
        raise FirmwareError("no firmware folder: pass --firmware-dir or set FIRMWARE_DIR")
    d = Path(d).resolve()
    if not d.is_dir():
        raise FirmwareError(f"firmware folder {d} does not exist")
    return d


def binary(fw_dir: Path, firmware: str) -> Path:
    b = fw_dir / ("arducopter/arducopter" if firmware == "arducopter" else "px4/bin/px4")
    if not (b.is_file() and os.access(b, os.X_OK)):
        raise FirmwareError(f"{b}: no executable {firmware} SITL binary there")
    return b


def read_param_file(path: str | Path) -> dict[str, float]:
    """``NAME VALUE  # comment`` per line (ArduPilot's .parm form; also used for PX4's). Raises
    :class:`FirmwareError` with the file and line of anything else."""
    out: dict[str, float] = {}
    for n, raw in enumerate(Path(path).read_text().splitlines(), 1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.replace(",", " ").split()
        if len(parts) != 2 or not parts[0].replace("_", "").isalnum():
            raise FirmwareError(f"{path}:{n}: expected 'NAME VALUE', got {raw.strip()!r}")
        try:
            out[parts[0]] = float(parts[1])
        except ValueError:
            raise FirmwareError(f"{path}:{n}: {parts[0]}: value {parts[1]!r} is not a number") from None
    return out


def port_free(kind: str, port: int) -> bool:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM if kind == "udp" else socket.SOCK_STREAM)
    try:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind(("127.0.0.1", port))
        return True
    except OSError:
        return False
    finally:
        s.close()


@dataclass
class FirmwareProcess:
    """One firmware SITL process in ``run_dir`` (created fresh), its output in ``log_path``.

    Async context manager: ``__aenter__`` lays out the folder and starts the process;
    ``__aexit__`` stops it (SIGINT, then SIGKILL after 5 s). Nothing happens in the
    constructor."""

    firmware: str
    fw_dir: Path
    run_dir: Path
    param_files: tuple[Path, ...] = ()
    instance: int = 0
    speedup: float = 1.0
    log_path: Path | None = None
    extra_args: tuple[str, ...] = ()  # more of the binary's options (ArduCopter --serialN ...)
    proc: asyncio.subprocess.Process | None = field(default=None, init=False)

    def __post_init__(self):
        if self.firmware not in FIRMWARES:
            raise FirmwareError(f"firmware must be one of {FIRMWARES}, got {self.firmware!r}")
        if not 0 <= self.instance < 50:
            raise FirmwareError(f"instance must be 0-49, got {self.instance}")
        if self.firmware == "px4" and self.instance > 9:
            # px4-rc.mavlink sends every instance above 9 to one offboard port (14549)
            raise FirmwareError(f"PX4 instance must be 0-9 (from 10 on all share offboard port 14549), got {self.instance}")
        self.ports = FirmwarePorts.of(self.firmware, self.instance)

    def command(self) -> tuple[list[str], dict[str, str]]:
        """argv and extra environment, for a run folder already laid out."""
        exe = binary(self.fw_dir, self.firmware)
        params: dict[str, float] = {}
        for f in self.param_files:
            params.update(read_param_file(f))
        if self.firmware == "arducopter":
            defaults = [str(self.fw_dir / "arducopter/copter.parm"), *(str(Path(f).resolve()) for f in self.param_files)]
            return ([str(exe), "--model", "JSON:127.0.0.1", "--speedup", f"{self.speedup:g}",
                     "-I", str(self.instance), "--defaults", ",".join(defaults), *self.extra_args], {})
        env = {"PX4_SYS_AUTOSTART": str(PX4_AUTOSTART), "PATH": f"{self.run_dir / 'bin'}:{os.environ.get('PATH', '')}"}
        for k, v in params.items():
            env[f"PX4_PARAM_{k}"] = f"{int(v)}" if float(v).is_integer() and abs(v) < 2**31 else f"{v:.9g}"
        return ([str(self.run_dir / "bin/px4"), "-d", "-i", str(self.instance), "-w", str(self.run_dir / "rootfs"),
                 str(self.fw_dir / "px4/etc")], env)

    def prepare(self) -> None:
        """A fresh run folder (no parameters or logs of an earlier run)."""
        if self.run_dir.exists():
            shutil.rmtree(self.run_dir)
        self.run_dir.mkdir(parents=True)
        for f in self.param_files:
            read_param_file(f)  # a bad file fails before anything starts
        if self.firmware == "px4":
            (self.run_dir / "rootfs").mkdir()
            bindir = self.run_dir / "bin"
            bindir.mkdir()
            src = self.fw_dir / "px4/bin"
            (bindir / "px4").symlink_to(binary(self.fw_dir, "px4"))
            for f in sorted(src.iterdir()):
                if f.name == "px4":
                    continue
                if f.is_symlink() or (f.stat().st_size < 16 and f.read_text().strip() == "px4"):
                    (bindir / f.name).symlink_to("px4")
                else:
                    shutil.copy(f, bindir / f.name)

    def check_ports(self) -> None:
        """Before anything binds them: the instance's physics and MAVLink ports are free."""
        kind = "udp" if self.firmware == "arducopter" else "tcp"
        mav_port = int(self.ports.mavlink.rsplit(":", 1)[1])
        mav_kind = "tcp" if self.firmware == "arducopter" else "udp"
        for k, p in ((kind, self.ports.physics), (mav_kind, mav_port)):
            if not port_free(k, p):
                raise FirmwareError(f"{k.upper()} port {p} of {self.firmware} instance {self.instance} is in use "
                                    f"(another SITL still running? pick another --instance)")

    async def __aenter__(self) -> FirmwareProcess:
        self.prepare()
        argv, env = self.command()
        out = open(self.log_path or self.run_dir / "firmware.txt", "wb")  # noqa: SIM115 - closed in __aexit__
        self._out = out
        self.proc = await asyncio.create_subprocess_exec(
            *argv, cwd=self.run_dir, env={**os.environ, **env}, stdin=asyncio.subprocess.DEVNULL,
            stdout=out, stderr=asyncio.subprocess.STDOUT, start_new_session=True)
        return self

    async def __aexit__(self, *exc) -> None:
        try:
            if self.proc is not None and self.proc.returncode is None:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(self.proc.pid, 2)
                try:
                    await asyncio.wait_for(self.proc.wait(), 5.0)
                except TimeoutError:
                    with contextlib.suppress(ProcessLookupError):
                        os.killpg(self.proc.pid, 9)
                    await self.proc.wait()
        finally:
            self._out.close()

    def logs(self) -> list[Path]:
        """The firmware's own flight logs of this run (ULog / dataflash), oldest first."""
        pat = ("rootfs/log/**/*.ulg",) if self.firmware == "px4" else ("logs/*.BIN", "logs/*.bin")
        found = [p for g in pat for p in self.run_dir.glob(g)]
        return sorted(found, key=lambda p: p.stat().st_mtime)
