"""sim_bridge/firmware/cpu_quota.py: a real kernel CPU quota around a real process."""

from __future__ import annotations

import subprocess
import sys

import pytest

from sim_bridge.firmware.cpu_quota import MIN_QUOTA_US, CpuQuota, available

BUSY = "import os, time\nt = time.monotonic()\nwhile time.monotonic() - t < {s}: pass\nprint(os.times().user + os.times().system)"


def _why_not() -> str | None:
    return available()


@pytest.mark.skipif(_why_not() is not None, reason=f"no CPU quota here: {_why_not()}")
@pytest.mark.parametrize("share", [0.25, 0.12])
def test_a_busy_process_in_the_quota_gets_its_share_and_the_cgroup_is_removed(share):
    with CpuQuota(share) as q:
        path = q.path
        assert q.quota_us >= MIN_QUOTA_US and q.quota_us / q.period_us == pytest.approx(share, rel=0.01)
        out = subprocess.run([*q.prefix(), sys.executable, "-c", BUSY.format(s=2.0)], capture_output=True,
                             text=True, check=True).stdout
        st = q.stats()
    cpu_s = float(out)
    # 2 s of wall: share x 2 s of CPU (the kernel's accounting is per period; a busy machine gives less)
    assert cpu_s <= share * 2.0 * 1.15 + 0.05
    assert cpu_s >= share * 2.0 * 0.4
    assert st.throttled_periods > 0.5 * st.periods and st.throttled_s > 0.5
    assert not path.exists()


def test_a_share_out_of_range_is_refused():
    for bad in (0.0, -0.1, 65.0):
        with pytest.raises(ValueError, match="CPU share"):
            CpuQuota(bad)


def test_a_share_below_the_kernels_minimum_quota_keeps_its_share_with_a_longer_period():
    q = CpuQuota(0.12)
    assert q.quota_us == MIN_QUOTA_US and q.period_us == round(MIN_QUOTA_US / 0.12)
    q = CpuQuota(0.5)
    assert (q.quota_us, q.period_us) == (2000, 4000)
