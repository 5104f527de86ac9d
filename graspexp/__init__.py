"""graspexp: learning grasp affordance densities (Detry et al.) in a MuJoCo simulation."""

import os

# Offscreen rendering with software Mesa unless the user chose a backend.
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

__version__ = "0.1.0"
