"""A learning environment on the compiled loop: Gymnasium (single and batched) and dm_env.

    import gymnasium, exosim.env
    env = gymnasium.make("exosim/Exo-v0", scenario="active-assistive", action="impedance")
    vec = exosim.env.make_vector(1024, action="torque")        # one batch of the compiled loop
    dm = exosim.env.DmEnv(action="admittance", seed=0)         # dm_env.Environment

Keyword arguments are exosim.env.core.EnvConfig's fields; the action modes, observations,
rewards and termination are documented there (and in the README). Gymnasium is the `env` extra
(`pip install 'exosim[env]'`); dm_env comes with dm-control.
"""

from __future__ import annotations

from exosim.env.core import ACTIONS, ADMITTANCE_BOUNDS, EnvConfig, ExoBatch, observation_names
from exosim.env.dm import DmEnv

try:
    import gymnasium
except ImportError:  # the env extra is not installed: dm_env and the core still work
    gymnasium = None

ENV_ID = "exosim/Exo-v0"

if gymnasium is not None:
    from exosim.env.gym import ExoEnv, ExoVectorEnv

    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point="exosim.env.gym:ExoEnv")


def make_vector(n: int, **kwargs):
    """N environments as one batched Gymnasium vector env (`ExoVectorEnv`)."""
    if gymnasium is None:
        raise ImportError("exosim.env.make_vector needs Gymnasium: pip install 'exosim[env]'")
    return ExoVectorEnv(n, **kwargs)


__all__ = ["ACTIONS", "ADMITTANCE_BOUNDS", "DmEnv", "ENV_ID", "EnvConfig", "ExoBatch", "make_vector",
           "observation_names"]
