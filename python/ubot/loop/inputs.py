"""The files and the port a run reads, opened once before it starts.

``RunConfig`` holds names; this opens them: the serial port's device check, the follow
mode's path CSV, its model and obstacles, the twin's cells, the goals file and the goals'
models (and whether those models can steer the bots apart).  Anything wrong is one
``ConfigError`` naming the setting, raised before the run makes its folder or touches the
rig.  The programs use what was read here: nothing is read twice.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..control.references import PATH_SHAPES, Reference, from_csv
from ..firmware.ports import PortError, check_port
from .config import ConfigError, RunConfig


@dataclass(frozen=True)
class RunInputs:
    """What a run read before it started (None: not used by this run)."""

    path: Reference | None = None  # follow: a CSV path (None: a built-in shape)
    model: object = None  # follow: the trained MismatchModel (None: eq. 7 with the nominal a0)
    obstacles_um: np.ndarray | None = None  # follow: (M, 3) x_um, y_um, radius_um from the file
    cells_um: np.ndarray | None = None  # twin: (M, 3) cells on the synthetic slide
    goal_cases: list | None = None  # goals: the cases of the goals file (``goals.read_goals``)
    goal_policy: object = None  # goals: the MultiBot of the models given (None: they are learned in the run)

    @classmethod
    def open(cls, cfg: RunConfig, where: str = "config") -> "RunInputs":
        """Check the port and read every file ``cfg`` names; ``ConfigError`` on the first bad one."""
        def bad(key, why):
            return ConfigError(f"{where}: '{key}' {why}")

        if cfg.twin is None:
            port = cfg.rig.port
            try:  # a file that is not a device is refused now; a missing one when the link opens
                if "://" in port or Path(port).exists():
                    check_port(port)
            except PortError as e:
                raise bad("port", str(e)) from None
        found = {}
        f = cfg.follow
        if cfg.mode == "follow":
            if f.path not in PATH_SHAPES:
                if not Path(f.path).is_file():
                    raise bad("path", f"must be one of {', '.join(PATH_SHAPES)} or an existing CSV file "
                                      f"(got {f.path!r})")
                try:
                    found["path"] = from_csv(f.path)
                except ValueError as e:
                    raise bad("path", str(e)) from None
            if f.model:
                found["model"] = _model("model", f.model, bad)
            if f.obstacles and f.obstacles != "detect":
                found["obstacles_um"] = _circles("obstacles", f.obstacles, bad, " (or detect)")
        if cfg.twin is not None:
            cells = cfg.twin.cells or (f.obstacles if cfg.mode == "follow" and f.obstacles != "detect" else "")
            if cells:  # the cells the planner avoids are on the twin's slide too
                found["cells_um"] = _circles("twin_cells" if cfg.twin.cells else "obstacles", cells, bad, "")
        if cfg.mode == "goals":
            found.update(_goals(cfg, bad))
        return cls(**found)


def _model(key, path, bad):
    from ..learn.model import MismatchModel

    if not Path(path).is_file():
        raise bad(key, f"is not a file (got {path!r})")
    try:
        return MismatchModel.load(path)
    except ValueError as e:
        raise bad(key, str(e)) from None


def _circles(key, path, bad, alternative):
    from ..policies import load_obstacles

    if not Path(path).is_file():
        raise bad(key, f"must be an existing CSV file with x_um,y_um,radius_um{alternative} (got {path!r})")
    try:
        return load_obstacles(path)
    except ValueError as e:
        raise bad(key, str(e)) from None


def _goals(cfg: RunConfig, bad) -> dict:
    from . import goals

    g = cfg.goals
    if not Path(g.file).is_file():
        raise bad("goals", f"must be an existing CSV file (got {g.file!r})")
    try:
        cases = goals.read_goals(g.file, cfg.camera.bots)
    except ValueError as e:
        raise bad("goals", str(e)) from None
    # building the policy refuses inseparable bots (NotSeparable, exit 2) now, before the rig starts
    pol = goals.policy(cfg, [_model("models", p, bad) for p in g.models]) if g.models else None
    return {"goal_cases": cases, "goal_policy": pol}
