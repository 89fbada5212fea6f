"""Settings of ``ubot run``: one validated file (TOML or JSON) plus command-line flags.

``loop.settings`` holds what can be set (``RunConfig``, nested in sections).  Users write
flat keys, in files and as flags (``learn_steps = 900``, ``--twin-unplug-at-s 3``); each
section field names its key (``KEYS``).  A file may also hold a section as a table of its
fields (``[twin]`` / ``{"twin": {...}}``): the resolved ``config.json`` a run writes beside
its log reads back that way.  Precedence: defaults < config file < flags.  An unknown key,
a wrong type or a value out of range is one error naming the key and the file.
``validate`` checks values only; the files a run reads (a path CSV, models, obstacles,
goals) and the serial port are checked when it opens them (``loop.inputs``).
"""
from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Callable

from ..control.references import HEADING_REFERENCES
from ..sim.physics import RIG_KINDS
from ..vision.cameras import CameraError, parse_spec
from .dashboard import DashboardError, is_loopback, parse_address
from .settings import (ALWAYS, DUTY_CEILING, F_LIMIT_HZ, MAX_BOTS, METHODS, MODES, PLANNERS, SECTIONS, TOP_HELP,
                       RunConfig, pair)

__all__ = ["ConfigError", "DUTY_CEILING", "F_LIMIT_HZ", "KEYS", "MODES", "RunConfig", "pair", "resolve", "to_dict",
           "to_json", "validate", "with_overrides"]


class ConfigError(ValueError):
    """A bad setting; the message names the key and where it came from."""


@dataclass(frozen=True)
class Key:
    """One flat key (a flag, a file's key): where it goes and how its value reads."""

    name: str
    section: str | None  # None: a top-level field (or ``twin``, which switches the section)
    field: str
    default: object  # as the user writes it (the flat form)
    help: str
    off: object = ALWAYS
    parse: Callable | None = None


def _flat_default(f) -> object:
    if f.default is None:
        return f.metadata["off"]
    if f.metadata["parse"] is not None:
        return ",".join(f"{v:g}" if isinstance(v, float) else str(v) for v in f.default)
    return f.default


def _keys() -> dict:
    keys = {name: Key(name, None, name, getattr(RunConfig, name), TOP_HELP[name]) for name in ("mode", "out_dir", "seed")}
    keys["twin"] = Key("twin", None, "twin", False, TOP_HELP["twin"])
    for sec, cls in SECTIONS.items():
        for f in fields(cls):
            name = f.metadata["key"] or f.name
            keys[name] = Key(name, sec, f.name, _flat_default(f), f.metadata["help"], f.metadata["off"],
                             f.metadata["parse"])
    return keys


KEYS = _keys()
_BY_FIELD = {(k.section, k.field): k for k in KEYS.values() if k.section}


def _typed(key: str, value, default, where: str):
    """``value`` as the type of ``default`` (bool, int, float or str), or a ConfigError."""
    typ = type(default)
    if typ is bool:
        if isinstance(value, bool):
            return value
        raise ConfigError(f"{where}: '{key}' must be true or false, not {value!r}")
    if typ is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: '{key}' must be an integer, not {value!r}")
        return value
    if typ is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ConfigError(f"{where}: '{key}' must be a finite number, not {value!r}")
        return float(value)
    if not isinstance(value, str):
        raise ConfigError(f"{where}: '{key}' must be a string, not {value!r}")
    return value


def _value(k: Key, value, where: str, flat: bool):
    """A user's value for ``k`` as the section field holds it: the off value (flat) or null
    (a table) is None, a parsed string or list is parsed."""
    if value is None and not flat and k.off is not ALWAYS:
        return None
    if k.parse is not None:
        if not (isinstance(value, str) or (not flat and isinstance(value, list))):
            raise ConfigError(f"{where}: '{k.name}' must be a string, not {value!r}")
        if value == k.off:
            return None
        try:
            return k.parse(value)
        except (ValueError, CameraError) as e:
            raise ConfigError(f"{where}: '{k.name}' {e}") from None
    value = _typed(k.name, value, k.default, where)
    return None if k.off is not ALWAYS and value == k.off else value


def read_file(path) -> dict:
    """Settings from a ``.toml`` or ``.json`` file (keys, and optionally section tables)."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read config: {exc.strerror or exc}") from exc
    try:
        if p.suffix == ".json":
            data = json.loads(text)
        else:
            try:
                import tomllib
            except ModuleNotFoundError:  # Python 3.10: the same parser, from PyPI
                import tomli as tomllib

            data = tomllib.loads(text)
    except (ValueError, json.JSONDecodeError) as exc:
        raise ConfigError(f"{p}: not valid {'JSON' if p.suffix == '.json' else 'TOML'}: {exc}") from exc
    if not isinstance(data, dict):
        raise ConfigError(f"{p}: the config must be a table of keys")
    return data


def _collect(where: str, data: dict, top: dict, sections: dict) -> None:
    """One source's keys into ``top`` (top-level fields, and ``twin`` on/off) and
    ``sections`` (``{section: {field: value}}``)."""
    for key, value in data.items():
        if key in SECTIONS and isinstance(value, dict):  # a section table, by field names
            if key == "twin":
                top["twin"] = True
            for name, v in value.items():
                k = _BY_FIELD.get((key, name))
                if k is None:
                    raise ConfigError(f"{where}: unknown setting '{key}.{name}'")
                sections.setdefault(key, {})[name] = (_value(k, v, where, flat=False), k.name, where)
            continue
        k = KEYS.get(key)
        if k is None:
            raise ConfigError(f"{where}: unknown setting '{key}'")
        if k.section is None:
            if key == "twin" and value is None:
                value = False
            top[key] = _typed(key, value, k.default, where)
        else:
            sections.setdefault(k.section, {})[k.field] = (_value(k, value, where, flat=True), k.name, where)


def resolve(file_path=None, overrides: dict | None = None) -> RunConfig:
    """Defaults, then the file's keys, then ``overrides`` (flags given); validated."""
    top, sections = {}, {}
    if file_path:
        _collect(str(file_path), read_file(file_path), top, sections)
    _collect("command line", overrides or {}, top, sections)
    twin_on = top.pop("twin", False)
    if not twin_on and sections.get("twin"):
        name, where = next(iter((n, w) for _v, n, w in sections["twin"].values()))
        raise ConfigError(f"{where}: '{name}' is a setting of the twin: needs --twin")
    built = {sec: cls(**{f: v for f, (v, _n, _w) in sections.get(sec, {}).items()})
             for sec, cls in SECTIONS.items() if sec != "twin" or twin_on}
    built.setdefault("twin", None)
    cfg = RunConfig(**top, **built)
    validate(cfg)
    return cfg


def with_overrides(cfg: RunConfig, **sections) -> RunConfig:
    """``cfg`` with fields of its sections replaced: ``with_overrides(cfg, rig={"f_hz": 8})``."""
    return replace(cfg, **{sec: replace(getattr(cfg, sec), **vals) for sec, vals in sections.items()})


def _bad(where: str, key: str, why: str, value) -> ConfigError:
    return ConfigError(f"{where}: '{key}' {why} (got {value!r})")


def _check_ranges(cfg: RunConfig, where: str) -> None:
    """Numbers within their ranges, and choices among their names."""
    def check(sec, name, ok: bool, why: str):
        if not ok:
            obj = getattr(cfg, sec) if sec else cfg
            key = _BY_FIELD[(sec, name)].name if sec else name
            raise _bad(where, key, why, getattr(obj, name))

    r, c, e, s, g = cfg.rig, cfg.camera, cfg.experiment, cfg.steer, cfg.goals
    check(None, "mode", cfg.mode in MODES, f"must be one of {', '.join(MODES)}")
    if cfg.twin is not None:
        check("twin", "kind", cfg.twin.kind in RIG_KINDS, f"must be one of {', '.join(RIG_KINDS)}")
    check("steer", "method", s.method in METHODS, f"must be one of {', '.join(METHODS)}")
    if cfg.mode == "experiment":
        check("experiment", "reference", e.reference in HEADING_REFERENCES,
              f"must be one of {', '.join(HEADING_REFERENCES)}")
    for sec, name in (("camera", "fps"), ("rig", "f_hz"), ("camera", "objective"), ("camera", "bot_diameter_um"),
                      ("rig", "link_timeout_s"), ("experiment", "return_tolerance_um"), ("follow", "path_size_um")):
        check(sec, name, getattr(getattr(cfg, sec), name) > 0, "must be > 0")
    check("rig", "f_hz", r.f_hz * 1.5 <= F_LIMIT_HZ,
          f"must be <= {F_LIMIT_HZ / 1.5:.1f} Hz (the firmware's {F_LIMIT_HZ:g} Hz limit, with room for vary_f)")
    check("rig", "amplitude", 0 < r.amplitude <= DUTY_CEILING,
          f"must be in (0, {DUTY_CEILING:.3g}] (the firmware's duty ceiling)")
    check("rig", "watchdog_ms", 100 <= r.watchdog_ms <= 10000, "must be 100..10000")
    check("camera", "um_per_px", c.um_per_px is None or c.um_per_px > 0, "must be >= 0 (0: from the objective)")
    check("experiment", "return_timeout_s", e.return_timeout_s >= 0, "must be >= 0")
    for sec, name, lo in (("experiment", "idle_steps", 2), ("experiment", "learn_steps", 10),
                          ("experiment", "sweeps", 1), ("experiment", "run_steps", 2), ("experiment", "trials", 1),
                          ("camera", "lost_frames_max", 1), ("rig", "baud", 1)):
        check(sec, name, getattr(getattr(cfg, sec), name) >= lo, f"must be >= {lo}")
    check("camera", "lost_total_max", c.lost_total_max is None or c.lost_total_max >= 0, "must be >= -1 (-1: no limit)")
    check("camera", "bots", 1 <= c.bots <= MAX_BOTS, f"must be 1..{MAX_BOTS}")
    check("camera", "exposure_us", c.exposure_us is None or c.exposure_us > 0, "must be >= 0 (0: the camera's own)")
    check("camera", "gain_db", c.gain_db is None or c.gain_db >= 0, "must be >= 0 dB (-1: the camera's own)")
    check("steer", "feedback_gain_per_s", s.feedback_gain_per_s >= 0, "must be >= 0")
    check("steer", "kappa", math.isfinite(s.kappa) and s.kappa >= 0, "must be a finite number >= 0")
    check("steer", "planner", not s.planner or s.planner in PLANNERS, f"must be one of {', '.join(PLANNERS)} (or empty)")
    check("experiment", "online_tau_s", e.online_tau_s is None or e.online_tau_s >= 0,
          "must be a finite number of seconds >= 0 (0: no forgetting), or -1 (off)")
    if cfg.twin is not None:
        t = cfg.twin
        check("twin", "drift_change_at_s", t.drift_change_at_s is None or t.drift_change_at_s >= 0,
              "must be a finite rig time >= 0 s, or -1 (constant drift)")
        check("twin", "bot_spacing_um", t.bot_spacing_um > 0, "must be > 0")
        check("twin", "rig_seed", t.rig_seed is None or t.rig_seed >= 0, "must be >= 0 (-1: --rig)")
    if cfg.mode == "goals":
        check("camera", "bots", c.bots >= 2, "must be >= 2 for goals")
        check("goals", "file", bool(g.file), "must be an existing CSV file")
        check("goals", "learn_f", len(g.learn_f) >= 2 and all(0 < v <= F_LIMIT_HZ for v in g.learn_f),
              f"needs two or more frequencies in (0, {F_LIMIT_HZ:g}] Hz")
        check("goals", "tolerance_um", g.tolerance_um > 0, "must be > 0")
        check("goals", "timeout_s", g.timeout_s > 0, "must be > 0")
        check("goals", "models", not g.models or len(g.models) == c.bots,
              f"names {len(g.models)} files for {c.bots} bots")


def validate(cfg: RunConfig, where: str = "config") -> None:
    """Values only: ranges, names, and settings that need one another.  Reads no file."""
    _check_ranges(cfg, where)
    e, s, f = cfg.experiment, cfg.steer, cfg.follow
    if e.online_tau_s is not None and cfg.mode != "experiment":
        raise _bad(where, "online_tau_s", "is for the experiment mode (its model is trained in the run)", e.online_tau_s)
    if s.kappa and cfg.mode == "follow":
        if not f.model:
            raise _bad(where, "kappa", "weighs a trained model's variance: needs --model", s.kappa)
        if cfg.planner_name() == "baseline":
            raise _bad(where, "kappa", "eq. 7 (baseline) has no model variance to weigh", s.kappa)
    if s.planner == "mpc" and cfg.mode == "follow" and not f.model:
        raise _bad(where, "planner", "mpc needs a trained model (--model)", s.planner)
    d = cfg.display
    if d.dashboard is not None:
        try:
            host, _ = parse_address(d.dashboard)
        except DashboardError as exc:
            raise ConfigError(f"{where}: 'dashboard' {exc}") from None
        if not is_loopback(host) and not d.dashboard_remote:
            raise _bad(where, "dashboard", "is beyond loopback: give --dashboard-remote too (requests then need its "
                                           "access token)", d.dashboard)
    if cfg.twin is None:
        if not cfg.rig.port:
            raise _bad(where, "port", "is needed without --twin (the firmware's serial port)", cfg.rig.port)
        if not cfg.camera.spec:
            raise _bad(where, "camera", "is needed without --twin (BACKEND:ID, e.g. opencv:0 or pylon:0; `ubot "
                                        "cameras` lists them)", cfg.camera.spec)
        try:
            parse_spec(cfg.camera.spec)
        except CameraError as exc:
            raise ConfigError(f"{where}: {exc}") from None
    elif cfg.twin.ceiling and cfg.mode != "experiment":
        raise _bad(where, "twin_ceiling", "plays the twin's true best command in the experiment: needs --twin and mode "
                                          "experiment", True)


def to_dict(cfg: RunConfig) -> dict:
    """The settings as nested plain values (tuples as lists, off as null)."""
    return json.loads(json.dumps(asdict(cfg)))


def to_json(cfg: RunConfig) -> str:
    """``config.json``: nested, and readable back by ``--config``."""
    return json.dumps(to_dict(cfg), indent=2) + "\n"
