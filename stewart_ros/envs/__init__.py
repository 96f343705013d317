"""Gymnasium environments on the verified dynamics: ``stewart_ros/Track-v0`` and ``stewart_ros/Hold-v0``
(stewart_ros.envs.single), and their native vector environment (stewart_ros.envs.vector), all on the
simulator's compiled step (stewart_ros.sim.env_kernels). Importing this package registers them.

One job per module: spaces (observation and action, element by element), reward, references (the
random smooth reference), options (the options and an episode's draws), engine (N platforms' rows and
their step), single, vector, render (rgb_array frames), registration.
"""

from stewart_ros.envs.registration import register_envs

register_envs()
