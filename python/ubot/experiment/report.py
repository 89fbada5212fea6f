"""Figures and the HTML page of ``ubot demo`` (matplotlib, headless)."""
from __future__ import annotations

import html
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..io.files import atomic_write_text  # noqa: E402
from ..learn.train import estimate_velocity  # noqa: E402
from .metrics import format_table, format_twin  # noqa: E402

C_DES, C_BASE, C_CORR = "tab:blue", "tab:orange", "tab:green"


def _cumulative_drift(verr: np.ndarray, dt_s: float) -> np.ndarray:
    """Cumulative trapezoidal integral of |velocity error| per axis (µm), paper Sec. V-B."""
    a = np.abs(verr)
    steps = 0.5 * (a[1:] + a[:-1]) * dt_s
    return np.vstack([np.zeros((1, 2)), np.cumsum(steps, axis=0)])


def write_demo_report(out: Path, cfg, metrics, model, p_des, v_des, results, logs0, learn_log) -> dict:
    dt = 1.0 / 30.0 if len(learn_log) < 2 else float(np.median(np.diff(learn_log.t)))
    figs = {}

    fig, ax = plt.subplots(figsize=(6, 6))
    for method, color in (("baseline", C_BASE), ("corrected", C_CORR)):
        for i, r in enumerate(results[method]):
            p = r["positions_um"]
            ax.plot(p[:, 0], p[:, 1], color=color, alpha=0.25, lw=0.8, label=method if i == 0 else None)
    ax.plot(p_des[:, 0], p_des[:, 1], "--", color=C_DES, lw=2, label="desired")
    ax.set_xlabel("x (µm)")
    ax.set_ylabel("y (µm)")
    ax.set_aspect("equal")
    ax.legend()
    ax.set_title(f"Trajectories, {len(results['baseline'])} trials")
    figs["trajectories"] = _save(fig, out / "trajectories.png")

    # GP prediction against the actual velocity error along baseline trial 0 (measured velocity)
    log = logs0["baseline"]
    v_meas = estimate_velocity(log)[:-1]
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
    figs["gp_error"] = _save(fig, out / "gp_error.png")

    fig, ax = plt.subplots(figsize=(8, 4))
    tt = dt * np.arange(len(v_des) + 1)
    for method, color in (("baseline", C_BASE), ("corrected", C_CORR)):
        d = np.mean([_cumulative_drift(r["velocity_error_um_s"], dt) for r in results[method]], axis=0)
        ax.plot(tt[1:], d[:, 0], color=color, label=f"{method} x")
        ax.plot(tt[1:], d[:, 1], color=color, ls=":", label=f"{method} y")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("cumulative drift (µm)")
    ax.set_title("Cumulative drift, ∫|v − v_d| dt per axis (mean over trials)")
    ax.legend()
    figs["drift"] = _save(fig, out / "drift.png")

    _write_html(out / "report.html", cfg, metrics, figs)
    return figs


def write_twin_report(out: Path, cfg, metrics, twin_results: dict) -> dict:
    """The twin's trajectories (true positions, each run against its own desired path)
    and its section of report.html."""
    fig, ax = plt.subplots(figsize=(6, 6))
    for method, color in (("baseline", C_BASE), ("corrected", C_CORR)):
        for i, r in enumerate(twin_results[method]):
            p, d = r["positions_um"] - r["desired_um"][0], r["desired_um"] - r["desired_um"][0]
            ax.plot(p[:, 0], p[:, 1], color=color, lw=1.0, label=method if i == 0 else None)
    ax.plot(d[:, 0], d[:, 1], "--", color=C_DES, lw=2, label="desired")
    ax.set_xlabel("x (µm, from the run's start)")
    ax.set_ylabel("y (µm)")
    ax.set_aspect("equal")
    ax.legend()
    ax.set_title(f"Digital twin, {len(twin_results['baseline'])} trials")
    figs = dict(metrics.get("figures") or {})
    figs["twin_trajectories"] = _save(fig, out / "twin_trajectories.png")
    _write_html(out / "report.html", cfg, {**metrics, "figures": figs}, figs)
    return figs


def _save(fig, path: Path) -> str:
    fig.tight_layout()
    tmp = path.with_name("." + path.name + ".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)
    return path.name


def _twin_html(metrics, figs) -> str:
    if "twin" not in metrics or "table" not in metrics["twin"] or "twin_trajectories" not in figs:
        return ""
    return (f"<h2>Digital twin: the same experiment through the whole chain</h2>"
            f"<p>The firmware binary in simavr drives a simulated rig (duties → coil currents → B(t) → dipole → "
            f"rolling), filmed by the synthetic microscope, tracked, steered by the C++ core "
            f"(<code>{html.escape(metrics['twin']['log'])}</code>).</p>"
            f"<pre>{html.escape(format_twin(metrics))}</pre><img src=\"{figs['twin_trajectories']}\">")


def _write_html(path: Path, cfg, metrics, figs) -> None:
    rows = []
    labels = {
        "final_position_error_um": ("Final position error", "µm"),
        "median_vx_error_um_s": ("Median |v<sub>x</sub>| error", "µm/s"),
        "median_vy_error_um_s": ("Median |v<sub>y</sub>| error", "µm/s"),
    }
    for key, (label, unit) in labels.items():
        r = metrics["table"][key]
        rows.append(
            f"<tr><td>{label}</td><td>{r['baseline']:.2f} {unit}</td><td>{r['corrected']:.2f} {unit}</td>"
            f"<td>{r['improvement_pct']:.0f} %</td></tr>"
        )
    m = metrics["model"]
    body = f"""<!doctype html><html><head><meta charset="utf-8"><title>ubot demo report</title>
<style>body{{font-family:sans-serif;max-width:960px;margin:2em auto}}table{{border-collapse:collapse}}
td,th{{border:1px solid #aaa;padding:4px 10px}}img{{max-width:100%}}</style></head><body>
<h1>ubot demo: in-silico experiment</h1>
<p>{cfg.trials} trials, {cfg.idle_steps} idle + {cfg.learn_steps} learning steps, {cfg.run_steps}-step
'{html.escape(cfg.reference)}' reference at f = {cfg.f_hz:g} Hz, seed {cfg.seed}.
â0 = {m['a0_hat_um']:.3f} µm (nominal {m['a0_nominal_um']:.3f}); D̂ = ({m['drift_hat_um_s'][0]:.2f}, {m['drift_hat_um_s'][1]:.2f}) µm/s
(true drift ({m['drift_true_um_s'][0]:.2f}, {m['drift_true_um_s'][1]:.2f}) µm/s).</p>
<h2>Table I (mean over trials)</h2>
<table><tr><th></th><th>Baseline</th><th>Corrected</th><th>Improvement</th></tr>{''.join(rows)}</table>
<h2>Trajectories</h2><p>Desired (dashed blue), baseline (orange), corrected (green), all trials overlaid.</p>
<img src="{figs['trajectories']}">
<h2>GP prediction of the velocity error</h2><img src="{figs['gp_error']}">
<h2>Cumulative drift</h2><img src="{figs['drift']}">
<pre>{html.escape(format_table(metrics))}</pre>
{_twin_html(metrics, figs)}
</body></html>
"""
    atomic_write_text(path, body)
