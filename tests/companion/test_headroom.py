"""companion/headroom.py: the before-arming verdict on the loop's CPU, and the budget config."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from aerial_common.yamlio import ConfigError
from companion.app_config import load_companion_config
from companion.headroom import (
    BudgetParams,
    ProbeMemory,
    available_cpu_share,
    judge,
    probe_done,
    probe_step,
)

ROOT = Path(__file__).resolve().parents[2]


def _probe(n: int, rate_hz: float, cpu_per_cycle_s: float, compute_ms: float = 0.5) -> ProbeMemory:
    """A probe of n cycles at ``rate_hz`` (autopilot and wall time alike), each costing
    ``cpu_per_cycle_s`` of CPU."""
    mem = ProbeMemory()
    for k in range(n + 1):
        t = k / rate_hz
        mem = probe_step(mem, 10.0 + t, 100.0 + t, 5.0 + k * cpu_per_cycle_s, compute_ms)
    return mem


def test_the_first_cycle_starts_the_clocks_and_the_probe_ends_after_probe_s():
    p = BudgetParams(probe_s=1.0)
    mem = probe_step(ProbeMemory(), 10.0, 100.0, 5.0, 9.9)
    assert mem.cycles == 0 and mem.compute_ms == () and not probe_done(mem, p)
    assert not probe_done(_probe(249, 250.0, 1e-3), p)
    assert probe_done(_probe(250, 250.0, 1e-3), p)


def test_a_loop_that_keeps_its_rate_within_the_load_fits():
    # 250 cycles in 1 s, 1.6 ms of CPU each: 40 % of a core; 80 % of a free core may be used
    h = judge(_probe(250, 250.0, 1.6e-3), 250.0, 1.0, BudgetParams(max_load=0.8))
    assert h.fits
    assert h.rate_hz == pytest.approx(250.0) and h.cpu_share == pytest.approx(0.4)
    assert h.compute_ms_p50 == pytest.approx(0.5)


@pytest.mark.parametrize("rate_kept,cpu_s,available,why", [
    (135.0, 1.85e-3, 1.0, "rate"),  # starved: the loop ran 135 of 250 Hz
    (250.0, 1.6e-3, 0.45, "load"),  # kept the rate but took 40 % of the 36 % it may use
])
def test_a_loop_that_does_not_fit_is_judged_so(rate_kept, cpu_s, available, why):
    h = judge(_probe(int(rate_kept), rate_kept, cpu_s), 250.0, available, BudgetParams(max_load=0.8))
    assert not h.fits
    text = h.describe()
    assert "at 250 Hz" in text and f"{h.rate_hz:.0f} Hz" in text and f"{100 * available:.0f} % of a core available" in text


def test_the_cpu_available_is_the_whole_core_when_free_and_less_beside_a_busy_process():
    # one burst alone; then beside a busy process pinned to the same core (skipped with one core)
    free = available_cpu_share()
    assert 0.3 < free <= 1.0  # a loaded test machine gives less than the whole core, never more
    if not hasattr(os, "sched_setaffinity"):
        pytest.skip("no CPU affinity on this platform")
    core = sorted(os.sched_getaffinity(0))[0]
    # the hog says when it spins: the 50 ms burst must not run while the hog's interpreter is
    # still starting (on a slow or loaded machine that takes longer than the burst)
    spin = f"import os, sys; os.sched_setaffinity(0, {{{core}}}); print('spinning', flush=True)\nwhile 1: pass"
    hog = subprocess.Popen([sys.executable, "-c", spin], stdout=subprocess.PIPE, text=True)
    before = os.sched_getaffinity(0)
    try:
        assert hog.stdout.readline().strip() == "spinning"
        os.sched_setaffinity(0, {core})
        shared = available_cpu_share()
    finally:
        os.sched_setaffinity(0, before)
        hog.kill()
        hog.wait()
        hog.stdout.close()
    assert shared < 0.75  # two busy threads on one core: about half each


def _cfg_with(text_old: str, text_new: str, name: str) -> Path:
    src = ROOT / "configs/companion/onboard_px4.yaml"
    text = src.read_text()
    assert text_old in text
    p = src.parent / f"_test_budget_{name}.yaml"  # beside the original: its relative paths hold
    p.write_text(text.replace(text_old, text_new, 1))
    return p


def test_the_onboard_configs_check_and_fall_back_and_the_sitl_configs_do_not():
    for name in ("onboard_px4", "onboard_ardupilot"):
        b = load_companion_config(ROOT / f"configs/companion/{name}.yaml").budget
        assert b.enabled and b.fallback_rate_hz == 125.0 and b.max_load == 0.8
    for name in ("sitl_px4", "sitl_ardupilot"):
        assert not load_companion_config(ROOT / f"configs/companion/{name}.yaml").budget.enabled


@pytest.mark.parametrize("old,new,words", [
    ("  fallback_rate_hz: 125 ", "  fallback_rate_hz: 300 ", ("budget.fallback_rate_hz", "below control_rate_hz")),
    ("  max_load: 0.8 ", "  max_load: 1.5 ", ("budget.max_load",)),
    ("  enabled: true\n  fallback", "  enabled: yes please\n  fallback", ("budget.enabled", "true or false")),
    ("  probe_s: 1.0 ", "  probe_s: 1.0\n  probe_hz: 3", ("budget", "probe_hz")),
])
def test_bad_budget_settings_are_refused_by_key(old, new, words):
    p = _cfg_with(old, new, words[0].replace(".", "_"))
    try:
        with pytest.raises(ConfigError) as e:
            load_companion_config(p)
    finally:
        p.unlink()
    for w in words:
        assert w in str(e.value)
