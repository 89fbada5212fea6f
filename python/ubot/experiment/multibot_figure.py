"""The figure of a multi-bot case: both paths and goals, and the (α, f) schedule over time."""
from __future__ import annotations

import numpy as np

from ..io.files import atomic_write_bytes

COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red")


def case_figure(case: dict, path, overwrite: bool = False, title: str = "") -> None:
    """Write a PNG: left the true paths (µm), starts, goals (with the success radius); right
    α (rad) and f (Hz) of every frame.  ``case``: ``run_case``'s result with ``trace``, plus
    ``starts`` and ``goals`` (N, 2) µm."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tr = case["trace"]
    p = np.asarray(tr["true_um"])
    goals = np.asarray(case["goals"])
    fig = plt.figure(figsize=(11, 5.2))
    ax = fig.add_subplot(1, 2, 1)
    for b in range(p.shape[1]):
        c = COLOURS[b % len(COLOURS)]
        ax.plot(p[:, b, 0], p[:, b, 1], color=c, lw=1.2, label=f"bot {b} (error {case['errors_um'][b]:.1f} µm)")
        ax.plot(*p[0, b], "o", color=c, ms=6)
        ax.plot(*goals[b], "x", color=c, ms=10, mew=2)
        ax.add_patch(plt.Circle(goals[b], 5.0, color=c, fill=False, ls=":"))
    ax.set_aspect("equal")
    ax.set_xlabel("x (µm)")
    ax.set_ylabel("y (µm)")
    ax.legend(loc="best", fontsize=8)
    t_goal = case.get("time_to_goal_s")
    ax.set_title(title or (f"both at their goals in {t_goal:.1f} s" if case.get("reached") else "not reached"))
    t = np.asarray(tr["t_s"]) - tr["t_s"][0]
    a1 = fig.add_subplot(2, 2, 2)
    a1.plot(t, np.asarray(tr["alpha_rad"]), ".", ms=2, color="k")
    a1.set_ylabel("α (rad)")
    a2 = fig.add_subplot(2, 2, 4, sharex=a1)
    a2.step(t, np.asarray(tr["f_hz"]), where="post", color="tab:purple")
    a2.set_ylabel("f (Hz)")
    a2.set_xlabel("t (s)")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue(), overwrite=overwrite)
