"""N Stewart platforms as one native Gymnasium vector environment, stepped in one kernel call:

    envs = gymnasium.make_vec("stewart_ros/Track-v0", num_envs=256, vectorization_mode="vector_entry_point")
    observations, infos = envs.reset(seed=0)        # env i seeded with 0 + i, as SyncVectorEnv seeds
    observations, rewards, terminated, truncated, infos = envs.step(actions)   # actions (256, 6)

Environment i under seed s is the single environment (stewart_ros.envs.single) under seed s + i, step
by step. ``autoreset_mode`` (metadata["autoreset_mode"]) is gymnasium's:

* NEXT_STEP (default): the step after an episode ends resets that environment: its observation is
  the new episode's first, its reward 0 and its flags False; its action is not used;
* SAME_STEP: an environment whose episode ends is reset in the same step; the observation returned
  is the new episode's, the last one is infos["final_obs"][i] (infos["final_info"] its info);
* DISABLED: no reset but by ``reset(options={"reset_mask": mask})``; stepping an ended one is an error.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from stewart_ros.envs.engine import Engine
from stewart_ros.envs.options import draw_episode, make_options
from stewart_ros.envs.render import draw_platform
from stewart_ros.envs.reward import reward
from stewart_ros.envs.single import RENDER_MODES, RESET_OPTIONS, check_reset_options, forces_of, render_fps
from stewart_ros.envs.spaces import action_space, observation_space
from stewart_ros.sim.env_kernels import ORIENTATION_ERROR, POSITION_ERROR, STOPPED


class StewartVectorEnv(VectorEnv):
    """``num_envs`` platforms of one task ("track" or "hold") and options (those of the single env), on
    ``threads`` kernel threads: 1 (the default) steps them on the calling thread, which a step of a
    few hundred of them (a few ms) needs on a loaded machine, where the threads of a parallel region
    wait for a core; more, or None (every core), pays on idle cores for large num_envs * frame_skip."""

    def __init__(
        self,
        num_envs: int = 1,
        task: str = "track",
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        render_mode: str | None = None,
        threads: int | None = 1,
        **options: Any,
    ):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs: expected a whole number >= 1, got {num_envs!r}")
        try:
            self.autoreset_mode = (
                autoreset_mode if isinstance(autoreset_mode, AutoresetMode) else AutoresetMode(autoreset_mode)
            )
        except ValueError:
            raise ValueError(
                f"autoreset_mode: expected one of {', '.join(m.value for m in AutoresetMode)}, got {autoreset_mode!r}"
            ) from None
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode: expected one of {', '.join(RENDER_MODES)} or None, got {render_mode!r}")
        self.options = make_options(task, options)
        self.num_envs, self.render_mode = int(num_envs), render_mode
        self.metadata = {
            "render_modes": RENDER_MODES,
            "render_fps": render_fps(self.options),
            "autoreset_mode": self.autoreset_mode,
        }
        self.engine = Engine(self.options, self.num_envs, threads)
        self.single_action_space = action_space(self.options.action, self.engine.max_force)
        self.single_observation_space = observation_space()
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self._rngs: list[np.random.Generator | None] = [None] * self.num_envs
        self._ended = np.zeros(self.num_envs, dtype=bool)  # the last step ended these episodes
        self._nothing = np.zeros(self.num_envs, dtype=bool)
        self._everything = np.ones(self.num_envs, dtype=bool)
        self._idle = np.zeros((self.num_envs, 6))

    # -- seeds and resets ---------------------------------------------------------------------

    def _load(self, mask: np.ndarray, seeds: list, reference) -> None:
        for i in np.flatnonzero(mask).tolist():
            if seeds[i] is not None or self._rngs[i] is None:
                self._rngs[i], _ = seeding.np_random(seeds[i])
            self.engine.load(i, draw_episode(self.options, self._rngs[i], reference))

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict | None = None):
        """Reset every environment (or those of options["reset_mask"]); seed s seeds environment i with
        s + i, a list one seed per environment; options["reference"]: a motion for these episodes."""
        if seed is None:
            seeds = [None] * self.num_envs
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed: expected one seed per environment ({self.num_envs}), got {len(seeds)}")
        given = check_reset_options(options, RESET_OPTIONS + ("reset_mask",))
        mask = given.pop("reset_mask", None)
        if mask is None:
            mask = self._everything
        else:
            mask = np.asarray(mask)
            if mask.shape != (self.num_envs,) or mask.dtype != np.bool_ or not mask.any():
                raise ValueError(f"reset_mask: expected {self.num_envs} bools, some True, got {mask!r}")
        self._load(mask, seeds, given.get("reference"))
        self.engine.run(self._idle, self._nothing, mask, self._rngs)
        self._ended[mask] = False
        return self.engine.observation.copy(), self._infos()

    # -- steps ----------------------------------------------------------------------------------

    def _infos(self) -> dict:
        engine = self.engine
        every = self._everything.copy()
        return {
            "computed_torque": engine.feedback.copy(),
            "_computed_torque": every,
            "position_error": engine.terms[:, POSITION_ERROR].copy(),
            "_position_error": every,
            "orientation_error": engine.terms[:, ORIENTATION_ERROR].copy(),
            "_orientation_error": every,
        }

    def step(self, actions):
        """One step of every environment (see the module docstring for the ended ones)."""
        engine, mode = self.engine, self.autoreset_mode
        forces = forces_of(actions, (self.num_envs, 6), self.options.action, engine.max_force)
        if mode == AutoresetMode.DISABLED and self._ended.any():
            raise ValueError(
                f"environment {int(np.flatnonzero(self._ended)[0])} ended: reset it "
                "(reset(options={'reset_mask': mask})) before stepping it (autoreset_mode DISABLED)"
            )
        resetting = self._ended if mode == AutoresetMode.NEXT_STEP else self._nothing
        if resetting.any():
            self._load(resetting, [None] * self.num_envs, None)
        stepped = ~resetting
        engine.run(forces, stepped, resetting, self._rngs)
        rewards = reward(self.options.weights, engine.terms)
        terminated = engine.terms[:, STOPPED] > 0
        truncated = engine.steps >= self.options.horizon
        rewards[resetting], terminated[resetting], truncated[resetting] = 0.0, False, False
        ended = terminated | truncated
        observations = engine.observation.copy()
        infos = self._infos()
        if mode == AutoresetMode.SAME_STEP and ended.any():
            final_obs = np.full(self.num_envs, None, dtype=object)
            for i in np.flatnonzero(ended).tolist():
                final_obs[i] = observations[i].copy()
            final_info = {**{k: v for k, v in infos.items()}}
            for key in [k for k in final_info if k.startswith("_")]:
                final_info[key] = ended.copy()
            self._load(ended, [None] * self.num_envs, None)
            engine.run(self._idle, self._nothing, ended, self._rngs)
            observations = engine.observation.copy()
            infos = self._infos()
            infos.update(final_obs=final_obs, _final_obs=ended.copy(), final_info=final_info, _final_info=ended.copy())
            self._ended[:] = False
        else:
            self._ended = ended
        return observations, rewards, terminated, truncated, infos

    def render(self):
        """The rgb_array frames (stewart_ros.envs.render) of every environment, a tuple."""
        if self.render_mode != "rgb_array":
            return None
        engine = self.engine
        return tuple(
            draw_platform(engine.constants[i], engine.x[i], engine.command[i], engine.max_force)
            for i in range(self.num_envs)
        )


class TrackVectorEnv(StewartVectorEnv):
    """stewart_ros/Track-v0, N at once."""

    def __init__(
        self,
        num_envs: int = 1,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        render_mode: str | None = None,
        threads: int | None = 1,
        **options: Any,
    ):
        super().__init__(num_envs, "track", autoreset_mode, render_mode, threads, **options)


class HoldVectorEnv(StewartVectorEnv):
    """stewart_ros/Hold-v0, N at once."""

    def __init__(
        self,
        num_envs: int = 1,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        render_mode: str | None = None,
        threads: int | None = 1,
        **options: Any,
    ):
        super().__init__(num_envs, "hold", autoreset_mode, render_mode, threads, **options)
