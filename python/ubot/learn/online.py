"""Online updates of a structured model (file version 2 or 3): each new row in O(M²).

The posterior of each axis' whitened feature weights u is Gaussian (``mean_weights``,
``posterior_cov``).  A new row's velocity ``v_k = (y_{k+1} − y_k)/Δ`` observes
``tᵀu + (e_{k+1} − e_k)/Δ + w`` (t the lagged query features of the commands in force,
e the tracking noise on positions, w the process noise, variance q/Δ): a Kalman update
of the state ``[u, e_k]`` augmented by the new ``e_{k+1}`` — exact for the MA(1) noise of
differenced positions, so that feeding the training rows one by one from the prior gives
the batch posterior.  With a forgetting time constant τ (s) the covariance relaxes toward
the prior's between rows, ``P ← ρ²P + (1−ρ²)P₀``, ``ρ = exp(−Δ/τ)``, while the mean keeps
its estimate: evidence older than ~τ weighs less than new rows (a drift that changes), and
what was learned about headings not visited lately is kept, not pulled back to the prior.

A drift that changes is its own state: each axis' weights are augmented by ``d``, the
drift's change since training (µm/s), which adds to the velocity of every row, field on or
off, with the prior sd ``drift_sd_um_s``; the model's ``drift_hat_um_s`` is the trained D̂
plus ``d``.  It is not left to the GP's constant harmonic, whose prior sd is the GP's
amplitude: after a step-out mean that is often ~0 (nothing left that varies with heading),
and a drift of a few µm/s would sit tens of prior sd out, where no filter goes.  By
default (``forget="drift"``) only ``d`` forgets; the heading-dependent mismatch is the
rig's coils and the bot, which do not change within a session, so their evidence is kept
whole.  ``forget="all"`` relaxes every weight.
"""
from __future__ import annotations

import math

import numpy as np


DRIFT_SD_UM_S = 1.0  # prior sd of the drift state (µm/s); with τ, a random walk of 2·sd²/τ (µm/s)² per s


class AxisFilter:
    """The Kalman state of one axis: weights mean ``m`` (M,) and covariance ``p`` (M, M),
    and the tracking noise of the newest position: mean, variance, covariance with u."""

    def __init__(self, mean, cov, tracking_var: float, process_var_rate: float, white_var: float = 0.0,
                 prior_var=None):
        """``prior_var`` (M,): the prior variances forgetting relaxes toward (1: whitened weights)."""
        self.m = np.array(mean, float)
        self.p = np.array(cov, float)
        self.prior_var = np.ones(self.m.size) if prior_var is None else np.array(prior_var, float)
        self.sp2 = float(tracking_var)
        self.q = float(process_var_rate)
        self.white = float(white_var)
        self.restart_chain()

    def restart_chain(self) -> None:
        """The next position's noise is independent of everything seen (a new run, a gap)."""
        self.c = np.zeros_like(self.m)
        self.ve = self.sp2
        self.me = 0.0

    def forget(self, rho: float, idx=None) -> None:
        """The weights keep their estimate; the covariance of those in ``idx`` (all: None)
        relaxes toward the prior's at ``ρ² = exp(−2Δ/τ)``, so newer rows weigh more: the
        covariance of a transition that scales those weights' deviations by ρ."""
        if rho >= 1.0:
            return
        if idx is None:
            idx = np.arange(self.m.size)
        self.p[idx, :] *= rho
        self.p[:, idx] *= rho
        self.p[idx, idx] += (1.0 - rho * rho) * self.prior_var[idx]
        self.c[idx] *= rho

    def update(self, h: np.ndarray, y: float, dt: float) -> None:
        """One row: ``y = hᵀu + (e_{k+1} − e_k)/dt + w`` (µm/s); O(M²)."""
        g_u = self.p @ h - self.c / dt
        g_ek = self.c @ h - self.ve / dt
        g_ek1 = self.sp2 / dt
        s = h @ g_u - g_ek / dt + g_ek1 / dt + self.q / dt + self.white
        r = y - (h @ self.m - self.me / dt)
        self.m += g_u * (r / s)
        self.p -= np.outer(g_u, g_u) / s
        self.c = -g_u * (g_ek1 / s)
        self.me = g_ek1 * r / s
        self.ve = self.sp2 - g_ek1 * g_ek1 / s


class OnlineMismatch:
    """Keeps ``model`` (a structured one) learning from each new row of a run, in place.

    Per frame: ``position(t_s, position_um)`` (closes the previous interval: its velocity
    updates the weights, with the model's lag — the commands in force are the lagged
    ones), then ``command(alpha_rad, f_hz)`` once the controller has chosen it with the
    updated model (``observe`` does both, for a log's rows).  Before a run's first
    command the field is taken as off.  The model's
    ``axes[i].mean_weights`` (and ``posterior_cov``) are updated; ``changed`` counts the
    updates so a controller knows to refresh its solver.  ``tau_s``: forgetting time
    constant (s); ``None`` or ``inf``: none; ``forget``: which weights forget (``"drift"``:
    the drift state; ``"all"``).  ``drift_sd_um_s``: prior sd of the drift's change since
    training (0: no drift state; the constant harmonic then forgets, as before it existed).
    """

    def __init__(self, model, tau_s: float | None = None, forget: str = "drift",
                 drift_sd_um_s: float = DRIFT_SD_UM_S):
        if model.version == 1:
            raise ValueError("online updates need a structured model (file version 2 or 3): train with the "
                             "structured learner")
        self.model = model
        self.tau_s = math.inf if tau_s is None else float(tau_s)
        if not (self.tau_s > 0):
            raise ValueError(f"online: the forgetting time constant must be > 0 s, got {tau_s}")
        sp2 = (model.noise.get("tracking_um") or 0.0) ** 2
        q = model.noise.get("process_um2_s") or 0.0
        white = model.noise.get("white_um2_s2") or 0.0
        if forget not in ("drift", "all"):
            raise ValueError(f"online: forget must be 'drift' or 'all', got {forget!r}")
        if not (math.isfinite(drift_sd_um_s) and drift_sd_um_s >= 0):
            raise ValueError(f"online: drift_sd_um_s must be a finite number >= 0, got {drift_sd_um_s!r}")
        self.drift_sd_um_s = float(drift_sd_um_s)
        self.drift0_um_s = np.array(model.drift_hat_um_s, float)
        self._d = 1 if drift_sd_um_s > 0 else 0  # the drift state, last in each axis' state
        self.filters, self._forget_idx = [], []
        for ax in model.axes:
            m_u = ax.n_terms
            mean = np.concatenate([ax.mean_weights, np.zeros(self._d)])
            cov = np.zeros((m_u + self._d, m_u + self._d))
            cov[:m_u, :m_u] = ax.posterior_cov
            prior = np.concatenate([np.ones(m_u), np.full(self._d, self.drift_sd_um_s ** 2)])
            cov[m_u:, m_u:] = np.diag(prior[m_u:])
            self.filters.append(AxisFilter(mean, cov, sp2, q, white, prior_var=prior))
            # without a drift state: harmonic 0 (times each f-feature), first in a ⊗ b
            drift_idx = np.array([m_u]) if self._d else np.arange(m_u // ax.sqrt_weights.size)
            self._forget_idx.append(None if forget == "all" else drift_idx)
        lag = model.lag_frames
        self._n = int(math.floor(lag + 1e-12))
        self._frac = lag - self._n
        self._cmds = []  # (alpha, f) of the latest commands, newest last
        self._last = None  # (t, position) of the latest frame
        self.changed = 0

    def _features(self, alpha: float, f: float) -> np.ndarray:
        """Query features of one command per axis (zero with the field off)."""
        m = self.model
        if not f > 0:
            return [np.zeros(ax.n_terms) for ax in m.axes]
        fs = (f - m.features.f_offset_hz) / m.features.f_scale_hz if m.features.use_f else None
        return [ax.query_features(np.array([alpha]), None if fs is None else np.array([fs]))[0] for ax in m.axes]

    def _mix(self):
        """Lagged mix of the commands in force over the latest interval: features (per axis),
        parametric velocity and prior mean (2,), share of field on."""
        m = self.model

        def cmd(j):
            i = len(self._cmds) - 1 - j
            return self._cmds[i] if i >= 0 else (0.0, 0.0)

        parts = [(1.0 - self._frac, cmd(self._n))] + ([(self._frac, cmd(self._n + 1))] if self._frac > 0 else [])
        feats = [np.zeros(ax.n_terms) for ax in m.axes]
        par = np.zeros(2)
        on = 0.0
        for w, (a, f) in parts:
            for i, ft in enumerate(self._features(a, f)):
                feats[i] += w * ft
            if f > 0:
                par += w * m.a0_hat_um * f * np.array([math.cos(a), math.sin(a)])
                # a grey-box prior mean is fixed: the weights learn what remains of it
                par += w * m.prior_error(a, f)[0]
                on += w
        return feats, par, on

    def position(self, t_s: float, position_um, new_chain: bool = False) -> bool:
        """Where the bot is at ``t_s``: closes the latest interval and updates the weights
        (O(M²) per axis).  ``new_chain``: a new run (no interval to close).  True if the
        model changed."""
        p = np.asarray(position_um, float)
        changed = False
        if new_chain or self._last is None:
            for flt in self.filters:
                flt.restart_chain()
            self._cmds.clear()
        elif self._cmds:
            t0, p0 = self._last
            dt = t_s - t0
            if dt > 0 and np.all(np.isfinite(p)):
                v = (p - p0) / dt
                feats, par, on = self._mix()
                rho = math.exp(-dt / self.tau_s) if math.isfinite(self.tau_s) else 1.0
                drift = np.array(self.model.drift_hat_um_s, float)
                for i, (flt, ax) in enumerate(zip(self.filters, self.model.axes)):
                    flt.forget(rho, self._forget_idx[i])
                    y = v[i] - self.drift0_um_s[i] - par[i] - on * ax.y_mean
                    # the drift moves every row, field on or off
                    flt.update(np.concatenate([feats[i], np.ones(self._d)]), y, dt)
                    m_u = ax.n_terms
                    ax.mean_weights = flt.m[:m_u].copy()
                    ax.posterior_cov = flt.p[:m_u, :m_u].copy()
                    if self._d:
                        drift[i] = self.drift0_um_s[i] + flt.m[m_u]
                self.model.drift_hat_um_s = drift
                self.changed += 1
                changed = True
        self._last = (float(t_s), p)
        return changed

    def command(self, alpha_rad: float, f_hz: float) -> None:
        """The command in force from the latest position's time on."""
        self._cmds.append((float(alpha_rad), float(f_hz)))
        del self._cmds[: max(0, len(self._cmds) - (self._n + 2))]

    def observe(self, t_s: float, position_um, alpha_rad: float, f_hz: float, new_chain: bool = False) -> bool:
        """``position`` then ``command``: one row of a run log (position at t, command sent then)."""
        changed = self.position(t_s, position_um, new_chain)
        self.command(alpha_rad, f_hz)
        return changed

    def push_to_core(self, core_model) -> None:
        """Copy the current weights and drift into the C++ core's model (``ubot._core.Model``), O(M)."""
        self.model.push_to_core(core_model)
