"""Controllers as objects: ``Baseline`` (eq. 7), ``Corrected`` (eq. 14, open loop),
``Feedback`` (closed loop on the learned feed-forward) and ``Mpc`` (receding horizon on
the learned model, in the C++ core; docs/planner.md).

Every policy is built from a model file and used the same way, on any plant whose action
means ``[α, γ, f]`` (rad, rad, Hz) and whose position is in µm::

    pol = Mpc.from_model("model.json", horizon_s=1.0)
    pol.reset("figure8", obstacles=[(40.0, 10.0, 8.0)])   # or an (N, 3) t_s,x_um,y_um array / a CSV
    alpha, gamma, f = pol.act(t_s, position_um)

``MultiBot`` steers several bots under one field to goals of their own
(``from_models([...])``, ``reset(goals_um)``, ``act(t_s, positions_um)``; docs/multibot.md).

Nothing here depends on ``ubot.sim``: ``ubot run``, ``ubot demo``, the benchmark and any
other simulator use the same objects.
"""
from .base import Policy, PolicyError, load_obstacles
from .feedforward import Baseline, Corrected, Feedback
from .mpc import Mpc
from .multibot import MultiBot, NotSeparable

POLICIES = {"baseline": Baseline, "corrected": Corrected, "feedback": Feedback, "mpc": Mpc}

__all__ = ["POLICIES", "Baseline", "Corrected", "Feedback", "Mpc", "MultiBot", "NotSeparable", "Policy", "PolicyError",
           "load_obstacles"]
