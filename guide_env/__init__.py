"""GuideDog simulation: a quadruped guide robot, an FCD-controlled rope and a blind human."""

from gymnasium.envs.registration import register

register(id="GuideDog-v0", entry_point="guide_env.env:GuideEnv", vector_entry_point="guide_env.vector_env:GuideDogVecEnv")
