"""A learning environment on the compiled loop: Gymnasium (single and batched) and dm_env.

    import gymnasium, mjexo.env
    env = gymnasium.make("mjexo/Exo-v0", scenario="active-assistive", action="impedance")
    vec = mjexo.env.make_vector(1024, action="torque")        # one batch of the compiled loop
    dm = mjexo.env.DmEnv(action="admittance", seed=0)         # dm_env.Environment

Keyword arguments are mjexo.env.core.EnvConfig's fields; the action modes, observations,
rewards and termination are documented there (and in the README). Gymnasium is the `env` extra
(`pip install 'mjexo[env]'`); dm_env comes with dm-control.
"""

from __future__ import annotations

from mjexo.env.core import ACTIONS, ADMITTANCE_BOUNDS, EnvConfig, ExoBatch, observation_names
from mjexo.env.dm import DmEnv

try:
    import gymnasium
except ImportError:  # the env extra is not installed: dm_env and the core still work
    gymnasium = None

ENV_ID = "mjexo/Exo-v0"

if gymnasium is not None:
    from mjexo.env.gym import ExoEnv, ExoVectorEnv

    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point="mjexo.env.gym:ExoEnv")


def make_vector(n: int, **kwargs):
    """N environments as one batched Gymnasium vector env (`ExoVectorEnv`)."""
    if gymnasium is None:
        raise ImportError("mjexo.env.make_vector needs Gymnasium: pip install 'mjexo[env]'")
    return ExoVectorEnv(n, **kwargs)


__all__ = ["ACTIONS", "ADMITTANCE_BOUNDS", "DmEnv", "ENV_ID", "EnvConfig", "ExoBatch", "make_vector",
           "observation_names"]
