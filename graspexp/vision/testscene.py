"""A small stand-alone scene for vision tests and benchmarks: textured floor, light, stereo rig.

It has the shared names (`floor`, `stereo_left`, `stereo_right`, `object`, `object_free`,
`object_visual`) so that vision code written against it runs unchanged on the platform scene.
"""

from __future__ import annotations

import numpy as np

from graspexp.vision.camera import LEFT, RIGHT

__all__ = ["camera_xyaxes", "stereo_scene_xml"]


def camera_xyaxes(position: np.ndarray, target: np.ndarray) -> np.ndarray:
    """MuJoCo `xyaxes` (6,) of a camera at `position` looking at `target`, world z up."""
    f = np.asarray(target, float) - np.asarray(position, float)
    f /= np.linalg.norm(f)
    x = np.cross(f, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(-f, x)
    return np.concatenate([x, y])


def stereo_scene_xml(
    object_xml: str = "",
    *,
    camera_position: tuple[float, float, float] = (0.95, 0.0, 0.60),
    target: tuple[float, float, float] = (0.45, 0.0, 0.0),
    baseline: float = 0.12,
    fovy: float = 50.0,
    toe_in_deg: float = 0.0,
    floor_texture: str = "checker",
) -> str:
    """MJCF of the test world. `object_xml` is inserted inside the body `object` (free joint).

    The cameras sit `baseline` apart along the rig's horizontal axis; `toe_in_deg` turns each
    towards the other (a non-rectified pair) to exercise rectification.
    """
    c = np.asarray(camera_position, float)
    axes = camera_xyaxes(c, target)
    right_dir = axes[:3]
    cams = []
    for name, sign in ((LEFT, -1.0), (RIGHT, 1.0)):
        p = c + sign * 0.5 * baseline * right_dir
        tgt = np.asarray(target, float) - sign * np.tan(np.radians(toe_in_deg)) * 0.0
        xa = camera_xyaxes(p, tgt) if toe_in_deg else axes
        if toe_in_deg:
            ang = -sign * np.radians(toe_in_deg)
            f = np.cross(axes[3:], axes[:3])
            x = axes[:3] * np.cos(ang) + np.cross(axes[3:], axes[:3]) * 0.0 + f * np.sin(ang)
            x /= np.linalg.norm(x)
            xa = np.concatenate([x, axes[3:]])
        cams.append(
            f'<camera name="{name}" pos="{p[0]:.6f} {p[1]:.6f} {p[2]:.6f}" '
            f'xyaxes="{" ".join(f"{v:.8f}" for v in xa)}" fovy="{fovy}"/>'
        )
    body = object_xml or '<geom name="object_visual" type="box" size="0.04 0.03 0.02"/>'
    return f"""
<mujoco model="vision_test">
  <visual><global offwidth="640" offheight="480"/><quality offsamples="0"/></visual>
  <asset>
    <texture name="floor_tex" type="2d" builtin="{floor_texture}" rgb1="0.35 0.38 0.33"
             rgb2="0.45 0.47 0.42" width="512" height="512" mark="random" random="0.02"
             markrgb="0.6 0.6 0.55"/>
    <material name="floor_mat" texture="floor_tex" texrepeat="6 6"/>
  </asset>
  <worldbody>
    <light pos="0.5 0 2.0" dir="0 0 -1" directional="true" diffuse="0.6 0.6 0.6"/>
    <light pos="1.2 -0.5 1.5" dir="-0.5 0.3 -1" diffuse="0.3 0.3 0.3"/>
    <geom name="floor" type="plane" size="2 2 0.05" material="floor_mat"/>
    <body name="object" pos="0.45 0 0.1">
      <freejoint name="object_free"/>
      {body}
    </body>
    {"".join(cams)}
  </worldbody>
</mujoco>
"""
