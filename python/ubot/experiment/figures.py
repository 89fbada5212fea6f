"""The figures of the report (matplotlib, headless); each function draws one and returns
its file name.  Units on every axis; colours: desired blue (dashed), baseline orange,
corrected green, the true plant's best command (the ceiling) grey."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

C_DES, C_BASE, C_CORR, C_ORACLE = "tab:blue", "tab:orange", "tab:green", "0.45"
METHOD_COLOURS = (("baseline", C_BASE), ("corrected", C_CORR))


def save(fig, path: Path) -> str:
    """Write the figure whole (a temporary file, then renamed) and close it."""
    fig.tight_layout()
    tmp = path.with_name("." + path.name + ".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)
    return path.name


def _arrows(ax, p: np.ndarray, color, every: int) -> None:
    """Direction arrows along a path (µm), one every ``every`` points."""
    for k in range(every // 2, len(p) - 1, every):
        d = p[k + 1] - p[k]
        if np.hypot(*d) > 0:
            ax.annotate("", xy=p[k] + d, xytext=p[k], arrowprops=dict(arrowstyle="-|>", color=color, lw=1.2))


def trajectories(out: Path, p_des: np.ndarray, results: dict, name: str = "trajectories.png",
                 title: str | None = None) -> str:
    """Every trial's path, the desired path, the start and the direction of travel."""
    fig, ax = plt.subplots(figsize=(6, 6))
    for method, color in METHOD_COLOURS:
        for i, r in enumerate(results[method]):
            p = r["positions_um"]
            ax.plot(p[:, 0], p[:, 1], color=color, alpha=0.25, lw=0.8, label=method if i == 0 else None)
        if results[method]:
            _arrows(ax, results[method][0]["positions_um"], color, max(len(p_des) // 6, 2))
    ax.plot(p_des[:, 0], p_des[:, 1], "--", color=C_DES, lw=2, label="desired")
    _arrows(ax, p_des, C_DES, max(len(p_des) // 6, 2))
    ax.plot(*p_des[0], "ko", ms=7, label="start")
    ax.set_xlabel("x (µm)")
    ax.set_ylabel("y (µm)")
    ax.set_aspect("equal")
    ax.legend(fontsize=8)
    ax.set_title(title or f"Trajectories, {len(results['baseline'])} trials")
    return save(fig, out / name)


def gp_against_heading(out: Path, model, train_alpha, train_verr, f_hz: float, true_err=None) -> str:
    """The learned velocity error against the heading at ``f_hz``: mean, 1σ and 2σ bands
    (latent), the training points, and (in simulation) the true mismatch."""
    a = np.linspace(-np.pi, np.pi, 721)
    mu, sd = model.predict_error(a, np.full_like(a, f_hz), return_std=True)
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for k, (axn, name) in enumerate(zip(axes, ("x", "y"))):
        axn.plot(train_alpha, train_verr[:, k], ".", color="0.6", ms=2, label="training points")
        axn.fill_between(a, mu[:, k] - 2 * sd[:, k], mu[:, k] + 2 * sd[:, k], color="tab:blue", alpha=0.2, label="2σ")
        axn.fill_between(a, mu[:, k] - sd[:, k], mu[:, k] + sd[:, k], color="tab:blue", alpha=0.35, label="1σ")
        axn.plot(a, mu[:, k], color="tab:red", lw=1.5, label="GP mean")
        if true_err is not None:
            axn.plot(a, true_err(a)[:, k], "k--", lw=1.0, label="true mismatch (simulator)")
        axn.set_ylabel(f"$v^e_{name}$ (µm/s)")
    axes[1].set_xlabel("heading α (rad)")
    axes[0].legend(ncol=5, fontsize=7)
    axes[0].set_title(f"Learned velocity error against the heading, f = {f_hz:g} Hz")
    return save(fig, out / "gp_vs_heading.png")


def gp_along_trial(out: Path, model, log, v_meas: np.ndarray) -> str:
    """The GP's prediction of the velocity error along one trial, against the measured one."""
    alpha, f = log.alpha[:-1], log.f[:-1]
    actual = v_meas - model.predict_parametric(alpha, f)
    mu, sd = model.predict_error(alpha, f, return_std=True, include_noise=True)
    t = log.t[:-1]
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for k, (axn, name) in enumerate(zip(axes, ("x", "y"))):
        axn.fill_between(t, mu[:, k] - 2 * sd[:, k], mu[:, k] + 2 * sd[:, k], color="tab:blue", alpha=0.25, label="2σ")
        axn.fill_between(t, mu[:, k] - sd[:, k], mu[:, k] + sd[:, k], color="tab:orange", alpha=0.5, label="1σ")
        axn.plot(t, mu[:, k], color="tab:red", lw=1.2, label="GP mean")
        axn.plot(t, actual[:, k], color="k", lw=0.8, label="actual")
        axn.set_ylabel(f"$v^e_{name}$ (µm/s)")
    axes[0].legend(ncol=4, fontsize=8)
    axes[1].set_xlabel("t (s)")
    axes[0].set_title("GP prediction of the velocity error (baseline trial 0)")
    return save(fig, out / "gp_error.png")


def cumulative_drift(out: Path, results: dict, dt_s: float, n_steps: int) -> str:
    """The paper's Fig. 6: ∫|v − v_d| dt per axis, mean over trials (µm)."""
    fig, ax = plt.subplots(figsize=(8, 4))
    tt = dt_s * np.arange(1, n_steps + 1)
    for method, color in METHOD_COLOURS + (("oracle", C_ORACLE),):
        if not results.get(method):
            continue
        d = np.mean([_cumulative(r["velocity_error_um_s"], dt_s) for r in results[method]], axis=0)
        label = "true plant's best" if method == "oracle" else method
        ax.plot(tt, d[:, 0], color=color, label=f"{label} x")
        ax.plot(tt, d[:, 1], color=color, ls=":", label=f"{label} y")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("cumulative drift (µm)")
    ax.set_title("Cumulative drift, ∫|v − v_d| dt per axis (mean over trials)")
    ax.legend(fontsize=8)
    return save(fig, out / "cumulative_drift.png")


def _cumulative(verr: np.ndarray, dt_s: float) -> np.ndarray:
    """Cumulative trapezoidal integral of |velocity error| per axis (µm), paper Sec. V-B."""
    a = np.abs(verr)
    steps = 0.5 * (a[1:] + a[:-1]) * dt_s
    return np.vstack([np.zeros((1, 2)), np.cumsum(steps, axis=0)])


def learning_sweep(out: Path, learn_log) -> str:
    """The learning phase: the commanded heading and frequency over time, and the bot's path."""
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4))
    t = learn_log.t
    a1.plot(t, learn_log.alpha, lw=0.8, label="α (rad)")
    a1.set_xlabel("t (s)")
    a1.set_ylabel("heading α (rad)")
    a1b = a1.twinx()
    a1b.plot(t, learn_log.f, color="tab:red", lw=0.8)
    a1b.set_ylabel("f (Hz)", color="tab:red")
    for ph, ls in (("idle", ":"), ("learn", "-")):
        m = learn_log.phase == ph
        if m.any():
            a1.axvspan(t[m][0], t[m][-1], color="0.9" if ph == "idle" else "none", zorder=0)
    a1.set_title("Learning sweep: commands (idle shaded)")
    p = learn_log.positions_um
    a2.plot(p[:, 0], p[:, 1], lw=0.6)
    a2.plot(*p[0], "ko", ms=6, label="start")
    a2.set_aspect("equal")
    a2.set_xlabel("x (µm)")
    a2.set_ylabel("y (µm)")
    a2.set_title("Learning sweep: the bot's path")
    a2.legend(fontsize=8)
    return save(fig, out / "learning_sweep.png")


def estimates_against_truth(out: Path, model, a0_true_um: float, drift_true_um_s, a0_nominal_um: float) -> str:
    """â0 and D̂ beside the simulator's true values (and the nominal a0 the controller
    started from)."""
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.6))
    a1.bar(["nominal", "learned â0", "true"], [a0_nominal_um, model.a0_hat_um, a0_true_um],
           color=["0.7", "tab:green", "k"])
    a1.set_ylabel("a0 (µm per turn)")
    a1.set_title("Effective radius a0")
    d_hat, d_true = np.asarray(model.drift_hat_um_s), np.asarray(drift_true_um_s)
    a2.quiver([0, 0], [0, 0], [d_true[0], d_hat[0]], [d_true[1], d_hat[1]], color=["k", "tab:green"],
              angles="xy", scale_units="xy", scale=1)
    lim = 1.3 * max(np.abs(np.concatenate([d_hat, d_true])).max(), 0.1)
    a2.set_xlim(-lim, lim)
    a2.set_ylim(-lim, lim)
    a2.set_aspect("equal")
    a2.set_xlabel("D_x (µm/s)")
    a2.set_ylabel("D_y (µm/s)")
    a2.set_title("Drift: learned D̂ (green), true (black)")
    return save(fig, out / "estimates.png")
