"""Simulator: rig physics (``physics``) and the Gymnasium env ``ubot/RollingUbot-v0``
(registered on ``import ubot``)."""
from .. import ENV_ID
from .env import RollingUbotEnv
from .physics import RIG_KINDS, RigParams, drift_at, field_eq1, make_rig, nominal_velocity, rolling_velocity, true_velocity


__all__ = ["ENV_ID", "RIG_KINDS", "RigParams", "make_rig", "RollingUbotEnv", "drift_at", "field_eq1", "nominal_velocity", "rolling_velocity", "true_velocity"]
