"""PNG figures in the spirit of the paper's: responses against the reference, joint angles,
coupling torque, NN outputs, and the true additional disturbance beside the NN's estimate."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # no screen on the bench or in CI
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from sim_bridge.scenario.runner import RunResult  # noqa: E402

_LABELS = ("x (m)", "y (m)", "z (m)", "phi (rad)", "theta (rad)", "psi (rad)")


def response_figure(path: Path, runs: list[RunResult], title: str) -> None:
    fig, axs = plt.subplots(2, 3, figsize=(14, 7), sharex=True)
    for i, ax in enumerate(axs.flat):
        ref_key, key, j = (("ref_pos_ned_m", "pos_ned_m", i) if i < 3
                           else ("rpy_desired_rad", "rpy_rad", i - 3))
        for r in runs:
            t = r.log["t_s"][:, 0]
            ax.plot(t, r.log[key][:, j], "--", lw=1.0, label=f"{r.controller}")
        r0 = runs[0]
        ax.plot(r0.log["t_s"][:, 0], r0.log[ref_key][:, j], "k-", lw=0.8, label="desired")
        ax.set_ylabel(_LABELS[i])
        ax.grid(alpha=0.3)
    for ax in axs[1]:
        ax.set_xlabel("t (s)")
    axs[0, 0].legend(fontsize=8)
    fig.suptitle(title + " (NED: z = -1 m is 1 m up)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def error_figure(path: Path, runs: list[RunResult], title: str) -> None:
    from sim_bridge.scenario.report import errors

    fig, axs = plt.subplots(2, 3, figsize=(14, 7), sharex=True)
    for r in runs:
        e = errors(r.log)
        t = r.log["t_s"][:, 0]
        for i, ax in enumerate(axs.flat):
            ax.semilogy(t, np.abs(e[:, i]) + 1e-9, lw=0.8, label=r.controller)
    for i, ax in enumerate(axs.flat):
        ax.set_ylabel("|error| " + _LABELS[i])
        ax.grid(alpha=0.3, which="both")
    axs[0, 0].legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def arm_figure(path: Path, run: RunResult) -> None:
    t = run.log["t_s"][:, 0]
    fig, axs = plt.subplots(1, 2, figsize=(12, 4))
    for j in range(run.log["q_rad"].shape[1]):
        axs[0].plot(t, run.log["q_rad"][:, j], label=f"q{j + 1}")
    axs[0].set_ylabel("joint angle (rad)")
    axs[0].legend(fontsize=8)
    for j, n in enumerate(("x", "y", "z")):
        axs[1].plot(t, run.log["coupling_torque_frd_nm"][:, j], label=f"tau_dis {n} (model)")
        axs[1].plot(t, run.log["mount_torque_frd_nm"][:, j], ":", label=f"tau_dis {n} (truth)")
    axs[1].set_ylabel("coupling torque, body (N m)")
    axs[1].legend(fontsize=7)
    for ax in axs:
        ax.set_xlabel("t (s)")
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def nn_figure(path: Path, run: RunResult) -> None:
    t = run.log["t_s"][:, 0]
    names = ("x (m/s^2)", "y (m/s^2)", "z (m/s^2)", "phi (rad/s^2)", "theta (rad/s^2)", "psi (rad/s^2)")
    fig, axs = plt.subplots(2, 3, figsize=(14, 7), sharex=True)
    for i, ax in enumerate(axs.flat):
        ax.plot(t, run.log["f_add_true"][:, i], color="0.6", lw=0.8, label="true additional")
        ax.plot(t, run.log["nn_output"][:, i], "r", lw=1.0, label="NN estimate")
        ax.set_ylabel(names[i])
        ax.grid(alpha=0.3)
    axs[0, 0].legend(fontsize=8)
    fig.suptitle(f"{run.controller}: NN outputs vs the true additional disturbance")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def model_check_figure(path: Path, t: np.ndarray, measured: np.ndarray, paper: np.ndarray,
                       exact: np.ndarray) -> None:
    fig, axs = plt.subplots(3, 1, figsize=(12, 8), sharex=True)
    for i, n in enumerate(("x", "y", "z")):
        axs[i].plot(t, measured[:, i], color="0.6", lw=0.7, label="measured (F/T at mount)")
        axs[i].plot(t, paper[:, i], "b", lw=0.9, label="paper form")
        axs[i].plot(t, exact[:, i], "r--", lw=0.9, label="exact form")
        axs[i].set_ylabel(f"tau_dis {n} (N m)")
        axs[i].grid(alpha=0.3)
    axs[0].legend(fontsize=8)
    axs[-1].set_xlabel("t (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
