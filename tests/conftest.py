import os

# Offscreen rendering on the CPU (Mesa); must be set before mujoco creates a GL context.
os.environ.setdefault("MUJOCO_GL", "egl")
