"""The report of ``ubot demo``: ``report.html`` with its figures (``figures``), a header
that traces it to the code and the settings that made it, and Table I with its spread,
the paper's in situ numbers and the ceiling (the true plant's best command)."""
from __future__ import annotations

import html
import json
import math
from dataclasses import asdict, dataclass
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from .. import __version__
from ..io.files import atomic_write_text
from ..learn.train import estimate_velocity, prepare_training
from . import figures
from .metrics import TABLE_ROWS, format_table, format_twin

# The figures every demo report holds (tests check each file is written and shown).
DEMO_FIGURES = ("trajectories", "gp_vs_heading", "gp_error", "cumulative_drift", "learning_sweep", "estimates")


def build_info() -> dict:
    """Version, commit and date of the code writing the report."""
    try:
        from .. import _core

        commit = getattr(_core, "__git_commit__", "unknown")
    except ImportError:  # pragma: no cover - without the compiled core
        commit = "unknown"
    return {"version": __version__, "commit": commit,
            "date": datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC")}


def true_a0_um(rig, f_hz: float, gamma_rad: float = math.pi / 2) -> float:
    """The rig's effective a0 (µm per turn): its mean rolling speed over the headings / f."""
    from ..sim.physics import rolling_velocity

    a = np.linspace(-np.pi, np.pi, 720, endpoint=False)
    return float(np.linalg.norm(rolling_velocity(a, gamma_rad, f_hz, rig), axis=1).mean() / f_hz)


@dataclass
class DemoTrials:
    """What the demo's figures show of its trials: the desired path (µm) and velocities
    (µm/s), each method's results, and the first trial's log of each method."""

    p_des: np.ndarray
    v_des: np.ndarray
    results: dict
    first_logs: dict


def write_demo_report(out: Path, cfg, metrics, model, trials: DemoTrials, learn_log, rig=None) -> dict:
    """Every figure of the demo and ``report.html``; returns {figure: file name}."""
    p_des, v_des, results, logs0 = trials.p_des, trials.v_des, trials.results, trials.first_logs
    dt = 1.0 / 30.0 if len(learn_log) < 2 else float(np.median(np.diff(learn_log.t)))
    figs = {"trajectories": figures.trajectories(out, p_des, results)}
    data = prepare_training(learn_log)
    true_err = None
    if rig is not None:
        from ..sim.physics import true_velocity

        def true_err(a):
            f = np.full_like(a, cfg.f_hz)
            return true_velocity(a, math.pi / 2, f, rig) - model.predict_parametric(a, f)
    at_f = np.abs(data.f_hz - cfg.f_hz) < 1e-6
    figs["gp_vs_heading"] = figures.gp_against_heading(out, model, data.alpha_rad[at_f], data.v_error_um_s[at_f],
                                                       cfg.f_hz, true_err)
    figs["gp_error"] = figures.gp_along_trial(out, model, logs0["baseline"], estimate_velocity(logs0["baseline"])[:-1])
    figs["cumulative_drift"] = figures.cumulative_drift(out, results, dt, len(v_des))
    figs["learning_sweep"] = figures.learning_sweep(out, learn_log)
    if rig is not None:
        figs["estimates"] = figures.estimates_against_truth(out, model, true_a0_um(rig, cfg.f_hz), rig.drift_um_s,
                                                            metrics["model"]["a0_nominal_um"])
    _write_html(out / "report.html", cfg, metrics, figs)
    return figs


def write_twin_report(out: Path, cfg, metrics, twin_results: dict) -> dict:
    """The twin's trajectories (true positions, each run against its own desired path)
    and its section of report.html."""
    d = twin_results["baseline"][0]["desired_um"] if twin_results["baseline"] else np.zeros((1, 2))
    shifted = {m: [{**r, "positions_um": r["positions_um"] - r["desired_um"][0]} for r in rs]
               for m, rs in twin_results.items()}
    figs = dict(metrics.get("figures") or {})
    figs["twin_trajectories"] = figures.trajectories(out, d - d[0], shifted, "twin_trajectories.png",
                                                     f"Digital twin, {len(twin_results['baseline'])} trials")
    _write_html(out / "report.html", cfg, {**metrics, "figures": figs}, figs)
    return figs


def _fmt_ci(ci, unit="") -> str:
    return "–" if any(math.isnan(v) for v in ci) else f"[{ci[0]:.2f}, {ci[1]:.2f}]{unit}"


def table_html(table: dict) -> str:
    """Table I: mean ± sd [95 % interval of the mean] per controller, the improvement with
    its bootstrap interval, the paper's in situ improvement, and the ceiling."""
    has_oracle = all("oracle" in table[k] for _, k, _ in TABLE_ROWS)
    head = ("<tr><th></th><th>Baseline</th><th>Corrected</th><th>Improvement [95 %]</th>"
            "<th>Paper, in situ</th>" + ("<th>True plant's best (ceiling)</th>" if has_oracle else "") + "</tr>")
    rows = []
    for label, key, unit in TABLE_ROWS:
        r = table[key]
        cells = [html.escape(label)]
        for m in ("baseline", "corrected"):
            s = r[f"{m}_spread"]
            cells.append(f"{r[m]:.2f} ± {s['sd']:.2f} {unit} {_fmt_ci(s['ci95'])}")
        cells.append(f"{r['improvement_pct']:.0f} % {_fmt_ci(r['improvement_ci95_pct'], ' %')}")
        cells.append(f"{r['paper_in_situ_improvement_pct']:.0f} %")
        if has_oracle:
            cells.append(f"{r['oracle']:.2f} {unit} ({r['oracle_improvement_pct']:.0f} %)")
        rows.append("<tr>" + "".join(f"<td>{c}</td>" for c in cells) + "</tr>")
    return f"<table>{head}{''.join(rows)}</table>"


def _twin_html(metrics, figs) -> str:
    if "twin" not in metrics or "table" not in metrics["twin"] or "twin_trajectories" not in figs:
        return ""
    return (f"<h2>Digital twin: the same experiment through the whole chain</h2>"
            f"<p>The firmware binary in simavr drives a simulated rig (duties → coil currents → B(t) → dipole → "
            f"rolling), filmed by the synthetic microscope, tracked, steered by the C++ core "
            f"(<code>{html.escape(metrics['twin']['log'])}</code>).</p>"
            f"<pre>{html.escape(format_twin(metrics))}</pre><img src=\"{figs['twin_trajectories']}\">")


def _img(figs, name, caption) -> str:
    return f"<h2>{caption}</h2><img src=\"{figs[name]}\">" if name in figs else ""


def _write_html(path: Path, cfg, metrics, figs) -> None:
    info = metrics.get("build") or build_info()
    m = metrics["model"]
    settings = html.escape(json.dumps(asdict(cfg), indent=1))
    body = f"""<!doctype html><html><head><meta charset="utf-8"><title>ubot demo report</title>
<style>body{{font-family:sans-serif;max-width:1000px;margin:2em auto}}table{{border-collapse:collapse}}
td,th{{border:1px solid #aaa;padding:4px 8px}}img{{max-width:100%}}pre.settings{{font-size:80%;background:#f6f6f6}}</style>
</head><body>
<h1>ubot demo: in-silico experiment</h1>
<p><b>ubot {html.escape(info['version'])}</b>, commit <code>{html.escape(info['commit'])}</code>,
written {html.escape(info['date'])}.</p>
<details><summary>Settings</summary><pre class="settings">{settings}</pre></details>
<p>{cfg.trials} trials, {cfg.idle_steps} idle + {cfg.learn_steps} learning steps, {cfg.run_steps}-step
'{html.escape(cfg.reference)}' reference at f = {cfg.f_hz:g} Hz, seed {cfg.seed}.
â0 = {m['a0_hat_um']:.3f} µm (nominal {m['a0_nominal_um']:.3f}); D̂ = ({m['drift_hat_um_s'][0]:.2f}, {m['drift_hat_um_s'][1]:.2f}) µm/s
(true drift ({m['drift_true_um_s'][0]:.2f}, {m['drift_true_um_s'][1]:.2f}) µm/s).</p>
<h2>Table I (mean ± sd over trials, [95 % interval of the mean])</h2>
{table_html(metrics['table'])}
<p>The ceiling is what the true plant's best command gives (the simulator knows the rig); the paper's numbers
are its in situ experiment (Table I).</p>
{_img(figs, 'trajectories', 'Trajectories: desired (dashed blue), baseline (orange), corrected (green); start marked, arrows show the direction')}
{_img(figs, 'gp_vs_heading', 'The learned velocity error against the heading, with its training points')}
{_img(figs, 'gp_error', 'GP prediction of the velocity error along a trial')}
{_img(figs, 'cumulative_drift', 'Cumulative drift (paper Fig. 6)')}
{_img(figs, 'learning_sweep', 'The learning sweep')}
{_img(figs, 'estimates', 'â0 and D̂ against the true values of the simulated rig')}
<pre>{html.escape(format_table(metrics))}</pre>
{_twin_html(metrics, figs)}
</body></html>
"""
    atomic_write_text(path, body)
