"""The environments' registration with Gymnasium: ``stewart_ros/Track-v0`` and ``stewart_ros/Hold-v0``,
each with its single env (stewart_ros.envs.single) and its native vector env
(stewart_ros.envs.vector, ``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")``).

setup.py declares ``register_envs`` under the ``gymnasium.envs`` entry point, for the tools that load
environment plugins from it. Gymnasium 1.x itself no longer reads that group (its plugin loader went
in 1.0), so with gymnasium 1.4 the environments are registered by importing stewart_ros.envs, which
``gymnasium.make("stewart_ros.envs:stewart_ros/Track-v0")`` does by itself.
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

NAMESPACE = "stewart_ros"
ENVIRONMENTS = {
    "Track-v0": ("stewart_ros.envs.single:TrackEnv", "stewart_ros.envs.vector:TrackVectorEnv"),
    "Hold-v0": ("stewart_ros.envs.single:HoldEnv", "stewart_ros.envs.vector:HoldVectorEnv"),
}


def register_envs() -> None:
    """Register every environment under the stewart_ros namespace (again: a no-op)."""
    for name, (entry_point, vector_entry_point) in ENVIRONMENTS.items():
        env_id = f"{NAMESPACE}/{name}"
        if env_id not in registry:
            # The episode's end is the environment's own (its ``duration``): no TimeLimit wrapper.
            register(id=env_id, entry_point=entry_point, vector_entry_point=vector_entry_point)
