"""Test-session set-up: offscreen rendering (software Mesa) unless the user chose a backend,
before any test module imports mujoco."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])
