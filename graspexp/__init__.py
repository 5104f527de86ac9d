"""graspexp: learning grasp affordance densities (Detry et al.) in a MuJoCo simulation.

Importing graspexp changes nothing in the environment. MuJoCo picks its OpenGL backend from
MUJOCO_GL when it is first imported, so the entry points choose it before that: the
`graspexp` command (graspexp/cli.py), the tests (tests/conftest.py), the benches
(bench/__init__.py) and the Makefile default to offscreen EGL (software Mesa) unless the user
set a backend.
"""

__version__ = "0.1.0"
