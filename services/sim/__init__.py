"""The MuJoCo simulator service: houses, the agent, its sensors and actions, geodesics."""

import os

# Offscreen rendering needs the GL platform chosen before mujoco is first imported; EGL works headless.
os.environ.setdefault("MUJOCO_GL", "egl")
