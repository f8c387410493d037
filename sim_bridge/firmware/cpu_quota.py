"""A kernel CPU quota for one process tree: the bench's stand-in for a slower onboard computer.

The Linux CFS bandwidth controller gives a cgroup ``quota_us`` of CPU time in every
``period_us`` and throttles its tasks for the rest of the period once they have used it. With a
4 ms period (one control period at 250 Hz) and a 1 ms quota, the companion gets a quarter of a
core in every control period, as it would on a core four times slower: the same work takes four
times the wall time. What it does not model: a slower core's smaller caches and slower memory
(the quota runs this machine's caches at full speed), a throttled task's wake-up latency on a
different scheduler, and the other processes of a real computer (here they run outside).

Both kernel interfaces are handled: cgroup v2 (``cpu.max`` = ``"quota period"``, in the unified
hierarchy with the ``cpu`` controller enabled) and v1 (``cpu.cfs_quota_us`` /
``cpu.cfs_period_us`` under the ``cpu`` controller's mount). Creating a cgroup needs root (or a
delegated sub-tree); :func:`available` says why not where it cannot.

``with CpuQuota(0.25) as q: argv = [*q.prefix(), "companion", "fly", ...]``: the prefix moves
the shell into the cgroup and execs the command, so the command and every thread and child it
starts run inside; the cgroup is removed on exit (its tasks moved back to the parent first).
"""

from __future__ import annotations

import contextlib
import os
import time
from dataclasses import dataclass
from pathlib import Path

#: the CFS period: one control period at 250 Hz, so a quota is a share of each period
PERIOD_US = 4000
#: the kernel's smallest quota (``cpu.cfs_quota_us`` >= 1 ms): 25 % of a 4 ms period
MIN_QUOTA_US = 1000
V2_ROOT = Path("/sys/fs/cgroup")
V1_CPU = Path("/sys/fs/cgroup/cpu")


class QuotaUnavailable(RuntimeError):
    """No CPU quota can be made here (no cpu controller, no permission); the message says which."""


@dataclass(frozen=True)
class QuotaStats:
    """From the cgroup's ``cpu.stat`` at the end: how often the kernel held the tasks back."""

    periods: int  # CFS periods the cgroup ran in
    throttled_periods: int  # of those, periods in which it used its quota up and was held
    throttled_s: float  # wall time its tasks spent held


def _hierarchy() -> tuple[str, Path]:
    """("v2", unified root) or ("v1", the cpu controller's root); raises QuotaUnavailable."""
    ctl = V2_ROOT / "cgroup.controllers"
    if ctl.exists() and "cpu" in ctl.read_text().split():
        return "v2", V2_ROOT
    if (V1_CPU / "cpu.cfs_quota_us").exists():
        return "v1", V1_CPU
    raise QuotaUnavailable(f"no CFS bandwidth control: neither {ctl} lists 'cpu' nor {V1_CPU}/cpu.cfs_quota_us "
                           "exists")


def available() -> str | None:
    """None when a quota can be made here; otherwise why not."""
    try:
        kind, root = _hierarchy()
    except QuotaUnavailable as exc:
        return str(exc)
    if not os.access(root, os.W_OK):
        return f"cgroup {kind} root {root} is not writable (creating a CPU quota needs root)"
    return None


class CpuQuota:
    """A cgroup with ``share`` of one core in every ``period_us``; a context manager."""

    def __init__(self, share: float, period_us: int = PERIOD_US, name: str | None = None):
        if not 0.0 < share <= 64.0:
            raise ValueError(f"CPU share must be in (0, 64] cores, got {share}")
        self.share, self.period_us = share, int(period_us)
        self.quota_us = round(share * self.period_us)
        if self.quota_us < MIN_QUOTA_US:  # the kernel refuses less; a longer period keeps the share
            self.period_us = round(MIN_QUOTA_US / share)
            self.quota_us = MIN_QUOTA_US
        self.name = name or f"aerial-companion-quota-{os.getpid()}-{round(share * 1000)}"
        self.path: Path | None = None
        self._kind = ""

    def __enter__(self) -> CpuQuota:
        self._kind, root = _hierarchy()
        path = root / self.name
        try:
            path.mkdir(exist_ok=True)
            if self._kind == "v2":
                (path / "cpu.max").write_text(f"{self.quota_us} {self.period_us}\n")
            else:
                (path / "cpu.cfs_period_us").write_text(f"{self.period_us}\n")
                (path / "cpu.cfs_quota_us").write_text(f"{self.quota_us}\n")
        except OSError as exc:
            with contextlib.suppress(OSError):
                path.rmdir()
            raise QuotaUnavailable(f"cannot set a CPU quota in {path}: {exc}") from exc
        self.path = path
        return self

    def prefix(self) -> tuple[str, ...]:
        """argv words to put before a command so that it runs inside the quota."""
        if self.path is None:
            raise RuntimeError("CpuQuota.prefix() outside its with-block")
        return ("sh", "-c", 'echo $$ > "$0/cgroup.procs" && exec "$@"', str(self.path))

    def stats(self) -> QuotaStats:
        if self.path is None:
            raise RuntimeError("CpuQuota.stats() outside its with-block")
        kv = dict(line.split() for line in (self.path / "cpu.stat").read_text().splitlines() if line.strip())
        throttled_us = int(kv["throttled_usec"]) if "throttled_usec" in kv else int(kv.get("throttled_time", 0)) / 1e3
        return QuotaStats(periods=int(kv.get("nr_periods", 0)), throttled_periods=int(kv.get("nr_throttled", 0)),
                          throttled_s=float(throttled_us) / 1e6)

    def __exit__(self, *exc) -> None:
        path, self.path = self.path, None
        if path is None:
            return
        parent = path.parent / "cgroup.procs"
        for _ in range(50):  # tasks still inside (a stopped flight's leftovers) go back to the parent
            pids = [p for p in (path / "cgroup.procs").read_text().split() if p]
            for pid in pids:
                with contextlib.suppress(OSError):
                    parent.write_text(pid)
            try:
                path.rmdir()
                return
            except OSError:
                time.sleep(0.02)
        path.rmdir()  # the last try raises, naming the cgroup left behind
