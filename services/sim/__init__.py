"""The MuJoCo simulator service: the agent in a compiled house, its sensors and actions, geodesics.

The house itself comes from tsnav.world; the GL platform is chosen where a context is opened
(render.py, MUJOCO_GL, EGL by default), not when this package is imported.
"""
