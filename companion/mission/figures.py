"""``companion mission plot``: the planned position (NED, relative to the start) and joint
trajectories of a mission on its nominal timeline, steps shaded and labelled."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from companion.mission.plan import MissionPlan, plan_reference


def plot_plan(plan: MissionPlan, out: Path, dt_s: float = 0.02) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.arange(0.0, plan.duration_s + dt_s, dt_s)
    samples = [plan_reference(plan, x) for x in t]
    pos = np.array([s.pos_ned_m for s in samples])
    q = np.array([s.q_rad for s in samples])
    pay = np.array([s.payload_kg for s in samples])
    fig, ax = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
    for i, lab in enumerate(("north", "east", "down")):
        ax[0].plot(t, pos[:, i], label=lab)
    ax[0].set_ylabel("position (m, NED)")
    for j in range(q.shape[1]):
        ax[1].plot(t, q[:, j], label=f"q{j + 1}")
    ax[1].set_ylabel("joint (rad, DH)")
    ax[2].step(t, pay, where="post")
    ax[2].set_ylabel("declared payload (kg)")
    ax[2].set_xlabel("mission time (s)")
    for a in ax:
        for k, s in enumerate(plan.segments):
            if k % 2:
                a.axvspan(s.t0_s, s.t1_s, color="0.93", zorder=0)
        a.grid(alpha=0.3)
    for s in plan.segments:
        ax[0].annotate(s.kind, (0.5 * (s.t0_s + s.t1_s), 1.0), xycoords=("data", "axes fraction"),
                       ha="center", va="bottom", fontsize=7, rotation=30)
    ax[0].legend(loc="lower right", fontsize=8)
    ax[1].legend(loc="lower right", fontsize=8, ncol=4)
    fig.suptitle(f"mission {plan.name}: planned trajectories ({plan.duration_s:.1f} s nominal)", y=0.99)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
