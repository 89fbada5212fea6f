"""Simulator: rig physics (``physics``) and the Gymnasium env ``ubot/RollingUbot-v0``."""
from gymnasium.envs.registration import register, registry

from .env import RollingUbotEnv
from .physics import RIG_KINDS, RigParams, drift_at, field_eq1, make_rig, nominal_velocity, rolling_velocity, true_velocity

ENV_ID = "ubot/RollingUbot-v0"
if ENV_ID not in registry:
    register(id=ENV_ID, entry_point="ubot.sim.env:RollingUbotEnv")

__all__ = ["ENV_ID", "RIG_KINDS", "RigParams", "make_rig", "RollingUbotEnv", "drift_at", "field_eq1", "nominal_velocity", "rolling_velocity", "true_velocity"]
