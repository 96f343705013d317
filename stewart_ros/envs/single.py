"""One Stewart platform as a Gymnasium environment: ``stewart_ros/Track-v0`` (TrackEnv: follow a 6-DOF
reference) and ``stewart_ros/Hold-v0`` (HoldEnv: hold home against an unknown payload and wrench).

    import gymnasium
    import stewart_ros.envs  # registers the environments (or make "stewart_ros.envs:stewart_ros/Track-v0")

    env = gymnasium.make("stewart_ros/Track-v0", action="normalized", frame_skip=5)
    observation, info = env.reset(seed=0)
    observation, reward, terminated, truncated, info = env.step(env.action_space.sample())

An episode starts on its reference (a random smooth one drawn at reset, stewart_ros.envs.references,
or the ``reference`` given) and runs ``duration`` s; each step holds the action over ``frame_skip``
control periods of ``control_period`` s, on the simulator's own step (stewart_ros.sim.env_kernels:
the end stops, the force clamp, the actuator and sensor models). ``terminated`` when a leg reaches an
end stop or the simulation faults, ``truncated`` at the horizon. The spaces: stewart_ros.envs.spaces;
the reward: stewart_ros.envs.reward; the options: stewart_ros.envs.options.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np

from stewart_ros.envs.engine import Engine
from stewart_ros.envs.options import EnvOptions, draw_episode, make_options
from stewart_ros.envs.render import draw_platform
from stewart_ros.envs.reward import reward
from stewart_ros.envs.spaces import action_space, observation_space
from stewart_ros.sim.env_kernels import ORIENTATION_ERROR, POSITION_ERROR, STOPPED

RENDER_MODES = ["rgb_array"]
ROW = 0  # the single environment is the engine's only row
RESET_OPTIONS = ("reference",)


def check_reset_options(options: dict | None, allowed=RESET_OPTIONS) -> dict:
    """reset's options, or ValueError naming an unknown one."""
    options = dict(options or {})
    unknown = sorted(set(options) - set(allowed))
    if unknown:
        raise ValueError(
            f"reset options: unknown {', '.join(map(str, unknown))}; expected some of {', '.join(allowed)}"
        )
    return options


def forces_of(actions, shape: tuple[int, ...], action: str, max_force: float) -> np.ndarray:
    """The leg forces (N) of actions of ``shape``: ValueError naming the action when its shape is another
    or it is not finite."""
    array = np.asarray(actions, dtype=float)
    if array.shape != shape:
        raise ValueError(
            f"action: expected shape {shape} (six leg forces{' per environment' if len(shape) > 1 else ''}), "
            f"got {array.shape}"
        )
    if not np.all(np.isfinite(array)):
        raise ValueError(f"action: not finite: {array.tolist()}")
    # C order, float64: the layout the kernel was compiled for (another would compile it again)
    return np.ascontiguousarray(array * max_force if action == "normalized" else array, dtype=np.float64)


def render_fps(options: EnvOptions) -> float:
    return 1.0 / (options.control_period * options.frame_skip)


class StewartEnv(gymnasium.Env):
    """One platform under a policy (see the module docstring); ``task`` "track" or "hold"."""

    metadata = {"render_modes": RENDER_MODES, "render_fps": 1000.0}

    def __init__(self, task: str = "track", render_mode: str | None = None, **options: Any):
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode: expected one of {', '.join(RENDER_MODES)} or None, got {render_mode!r}")
        self.options = make_options(task, options)
        self.render_mode = render_mode
        self.metadata = {**type(self).metadata, "render_fps": render_fps(self.options)}
        self.engine = Engine(self.options, 1)
        self.action_space = action_space(self.options.action, self.engine.max_force)
        self.observation_space = observation_space()
        self._none, self._one = np.zeros(1, dtype=bool), np.ones(1, dtype=bool)
        self._forces = np.zeros((1, 6))

    def _info(self) -> dict:
        engine = self.engine
        return {
            "computed_torque": engine.feedback[0].copy(),
            "position_error": float(engine.terms[0, POSITION_ERROR]),
            "orientation_error": float(engine.terms[0, ORIENTATION_ERROR]),
            "end_stop_contacts": engine.contacts(0),
            "fault": engine.fault(0),
        }

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """A new episode: its plant and reference drawn from the environment's generator (seeded by
        ``seed``); ``options``: {"reference": a motion} for this episode only."""
        super().reset(seed=seed)
        given = check_reset_options(options)
        episode = draw_episode(self.options, self.np_random, given.get("reference"))
        self.engine.load(0, episode)
        self.engine.run(self._forces, self._none, self._one, (self.np_random,))
        return self.engine.observation[0].copy(), self._info()

    def step(self, action):
        """One step: the action (six leg forces, see stewart_ros.envs.spaces) held over frame_skip control periods."""
        self._forces[0] = forces_of(action, (6,), self.options.action, self.engine.max_force)
        engine = self.engine
        engine.run(self._forces, self._one, self._none, (self.np_random,))
        value = float(reward(self.options.weights, engine.terms)[0])
        return (
            engine.observation[0].copy(),
            value,
            bool(engine.terms[0, STOPPED]),
            bool(engine.steps[0] >= self.options.horizon),
            self._info(),
        )

    def render(self):
        """An RGB image (H, W, 3) of the platform now (stewart_ros.envs.render), for render_mode "rgb_array"."""
        if self.render_mode != "rgb_array":
            return None
        engine = self.engine
        return draw_platform(engine.constants[ROW], engine.x[ROW], engine.command[ROW], engine.max_force)


class TrackEnv(StewartEnv):
    """stewart_ros/Track-v0: follow a 6-DOF reference (random and smooth, or given)."""

    def __init__(self, render_mode: str | None = None, **options: Any):
        super().__init__("track", render_mode, **options)


class HoldEnv(StewartEnv):
    """stewart_ros/Hold-v0: hold home against a payload and an external wrench drawn at reset, with the
    plant's actuator lag, friction and sensors randomised (stewart_ros.envs.options.HOLD_RANDOMIZATION)."""

    def __init__(self, render_mode: str | None = None, **options: Any):
        super().__init__("hold", render_mode, **options)
