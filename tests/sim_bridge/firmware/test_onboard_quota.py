"""The companion in a slower computer's CPU on real PX4 SITL: alone inside a kernel CPU quota
(``sim-bridge firmware-flight --companion-cpu PCT``), with its before-arming check on and the
onboard configs' 125 Hz fallback and load limit: the README's quota table. In 12 % and 25 % of
a core neither 250 nor 125 Hz fits and it refuses before arming, naming what it measured; in
40 % it flies the rate that fitted (250 Hz or the fallback) and holds. The full table, both firmwares and the loop without the
check: ``python -m scripts.onboard_quota`` (docs/performance.md)."""

from __future__ import annotations

import csv
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from sim_bridge.firmware.cpu_quota import available
from tests.sim_bridge.firmware.test_real_firmware import FW, MISSION, ROOT, _need

pytestmark = [pytest.mark.sitl, pytest.mark.firmware,
              pytest.mark.skipif(available() is not None, reason=f"no CPU quota here: {available()}")]


def _quota_flight(tmp_path: Path, pct: float, instance: int) -> tuple[subprocess.CompletedProcess, Path]:
    _need("px4")
    out = tmp_path / f"q{pct:g}"
    cmd = [str(Path(sys.executable).parent / "sim-bridge"), "firmware-flight", "px4",
           str(ROOT / "configs/vehicles/paper_quad.yaml"), "annb", str(MISSION), str(out), "--firmware-dir", str(FW),
           "--instance", str(instance), "--timeout", "400", "--companion-cpu", f"{pct:g}", "--budget", "on",
           "--fallback-rate-hz", "125"]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=500, cwd=ROOT), out


def _verdicts_follow_their_rule(flight: dict) -> list[dict]:
    verdicts = flight["headroom"]
    assert verdicts and [v["configured_rate_hz"] for v in verdicts] == [250, 125][:len(verdicts)], verdicts
    for v in verdicts:
        kept = v["rate_hz"] >= 0.95 * v["configured_rate_hz"] and v["cpu_share"] <= v["max_load"] * v["available_share"]
        assert v["fits"] == kept, v
    return verdicts


def _refused_never_armed(r, out: Path, flight: dict, tail: str) -> None:
    assert r.returncode == 5 and flight["cycles"] == 0, tail
    assert flight["outcome"].startswith("refused before arming: the control loop does not fit this computer"), tail
    with open(out / "truth.csv") as f:  # never left the ground: the vehicle was not armed
        z = [float(row["z_ned_m"]) for row in csv.DictReader(f)]
    assert z[0] - min(z) < 0.05, z[0] - min(z)  # NED: up is z falling


def _names_the_share_it_measured(outcome: str, verdict: dict, quota_pct: int) -> None:
    """The refusal names the share of a core it measured (the verdict's): never more than the
    quota gives (rounding aside), less on a busy machine (24 % of a 25 % quota beside two hogs)."""
    m = re.search(r"with (\d+) % of a core available", outcome)
    assert m is not None, outcome
    assert int(m.group(1)) == round(100 * verdict["available_share"]) <= quota_pct + 1, (outcome, verdict)


def test_in_12_percent_of_a_core_the_companion_refuses_before_arming(tmp_path):
    from companion.fly_cli import FlyExit

    r, out = _quota_flight(tmp_path, 12, instance=5)
    tail = "\n".join((r.stdout + r.stderr).splitlines()[-20:])
    flight = json.loads((out / "flight" / "flight.json").read_text())
    _refused_never_armed(r, out, flight, tail)
    assert "at 125 Hz" in flight["outcome"], flight["outcome"]
    assert r.returncode == FlyExit.REFUSED, tail
    verdicts = _verdicts_follow_their_rule(flight)  # judged by its own rule on what it measured
    _names_the_share_it_measured(flight["outcome"], verdicts[-1], 12)
    assert [h["configured_rate_hz"] for h in verdicts] == [250, 125] and not any(h["fits"] for h in verdicts), verdicts
    assert all(h["available_share"] < 0.2 for h in verdicts), verdicts
    assert flight["mission_start_autopilot_s"] is None
    rec = json.loads((out / "firmware_flight.json").read_text())
    assert rec["cpu_quota"]["throttled_periods"] > 0 and rec["cpu_quota"]["period_us"] > 4000  # 1 ms in 8.3 ms


#: the README's quota table (PX4 quad, check on; ``python -m scripts.onboard_quota --docs``): in
#: 40 % of a core, three flights (250 Hz fitted twice, the 125 Hz fallback once), ANNB X / Y at
#: most 25.4 / 6.9 mm; bounded at twice the figure. In 25 % and 12 % it refused.
README_40_X_M, README_40_Y_M = 0.0254, 0.0069


def test_in_40_percent_of_a_core_the_companion_flies_the_rate_its_check_found_to_fit(tmp_path):
    """The onboard configs' rule (80 % of the CPU available): in 40 % of a core the 250 Hz loop
    (26-40 % of this core, the host's moment) fits or not, and the 125 Hz fallback does.
    Whichever the verdicts, each follows its rule, the flight flies the rate of the verdict that
    fitted and keeps it, and holds within twice the README's worst figure; a refusal never arms."""
    r, out = _quota_flight(tmp_path, 40, 5)
    tail = "\n".join((r.stdout + r.stderr).splitlines()[-20:])
    flight = json.loads((out / "flight" / "flight.json").read_text())
    verdicts = _verdicts_follow_their_rule(flight)
    if not verdicts[-1]["fits"]:
        _refused_never_armed(r, out, flight, tail)
        return
    assert r.returncode == 0, tail
    rate = verdicts[-1]["configured_rate_hz"]
    assert flight["control_rate_hz"] == rate and flight["outcome"] == "landed and disarmed"
    assert flight["loop_rate_hz_mean"] >= 0.9 * rate, flight["loop_rate_hz_mean"]
    m = json.loads((out / "flight" / "results.json").read_text())["controllers"]["annb"]["metrics"]["arm_motion"]
    assert m["x"]["rmse"] <= 2 * README_40_X_M and m["y"]["rmse"] <= 2 * README_40_Y_M, (m["x"], m["y"], flight["loop_rate_hz_mean"])


def test_in_25_percent_of_a_core_neither_rate_fits_and_it_refuses(tmp_path):
    """The README's 25 % row: the 125 Hz loop needs more than 80 % of a quarter of this core.
    A faster machine may find that it fits: then it flies 125 Hz and holds."""
    r, out = _quota_flight(tmp_path, 25, 5)
    tail = "\n".join((r.stdout + r.stderr).splitlines()[-20:])
    flight = json.loads((out / "flight" / "flight.json").read_text())
    verdicts = _verdicts_follow_their_rule(flight)
    assert not verdicts[0]["fits"], verdicts[0]  # 250 Hz in a quarter of a core: never
    if not verdicts[-1]["fits"]:
        _refused_never_armed(r, out, flight, tail)
        _names_the_share_it_measured(flight["outcome"], verdicts[-1], 25)
        return
    assert r.returncode == 0 and flight["control_rate_hz"] == 125, tail
    m = json.loads((out / "flight" / "results.json").read_text())["controllers"]["annb"]["metrics"]["arm_motion"]
    assert m["x"]["rmse"] <= 2 * README_40_X_M and m["y"]["rmse"] <= 2 * README_40_Y_M, (m["x"], m["y"])
