"""The built-in teacher: antipodal grasps sampled on an object's mesh (paper §6.1, for when no
demonstration exists).

A grasp is the TCP pose in the object frame (DESIGN.md: origin midway between the pads, +z the
approach, +y the closing line; quaternions w, x, y, z; metres). The teacher:

1. samples points p1 uniformly on the mesh's surface (area-weighted), with their outward face
   normals n1;
2. casts a ray from p1 along u = -n1 into the object; its first exit from the surface is p2,
   with outward normal n2, and the width is w = |p2 - p1|;
3. keeps the pair when it is antipodal: min_width <= w <= the gripper's stroke
   (`gripper.max_opening`) less `stroke_margin`, and both contact normals lie inside the
   friction cone of the closing line, half-angle atan(mu): angle(u, -n1) <= atan(mu) (0 by
   construction) and angle(u, n2) <= atan(mu), with mu the smaller of the pads' friction
   (`gripper.pad_friction`) and the object's;
4. puts the TCP at (p1 + p2) / 2 with +y = u, and turns the approach +z about the closing line
   by a uniform random angle, up to `approach_tries` times, until the gripper clears the
   object (below); a pair whose every try collides is dropped.

Clearance is checked, cheaply, against points sampled uniformly on the mesh's surface (one
per `clearance_spacing`^2 of area: about every 4 mm, 1,000 to 50,000 points): none may lie
within half that spacing of robot.xml's finger boxes (pad, plate, jaw) swept from fully open
to closed on the contacts (1 mm short of them), nor of the open fingers' and the gripper
housing's boxes swept back along -z by the pre-grasp distance (the straight approach). Not
checked: the floor (grasps from below the resting object are in the list; the planner and the
experiment find them unreachable), the arm above the housing, and parts of the object thinner
than the points' spacing. Cost: a few seconds per 100 grasps for the knife, about a minute for
the pan and the basket, whose many thin-walled pairs collide in every approach.
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path
from typing import NamedTuple

import numpy as np
import trimesh

from graspexp import se3
from graspexp.config import GripperSection
from graspexp.errors import GraspexpError
from graspexp.grasp_file import density_from_grasps, read_grasps, write_grasps
from graspexp.objects import ObjectModel, load_object

__all__ = ["TeacherGrasps", "antipodal_grasps", "finger_boxes", "ray_exits", "teacher_density_file"]

# Boxes of the gripper in the TCP frame (assets/robot/robot.xml), (x, y, z) lower and upper
# corners in metres. A finger part's y is measured from its pad's face (the +y finger; the other
# mirrors it): pad, plate, jaw.
_FINGER_PARTS = (
    ((-0.011, 0.000, -0.0100), (0.011, 0.003, 0.0100)),
    ((-0.011, 0.003, -0.0620), (0.011, 0.011, 0.0100)),
    ((-0.015, 0.003, -0.0625), (0.015, 0.025, -0.0485)),
)
_HOUSING = ((-0.035, -0.045, -0.1525), (0.035, 0.045, -0.0625))
_CONTACT_CLEARANCE = 0.001  # m: the closed pads' faces stop this short of the contacts


class TeacherGrasps(NamedTuple):
    """Antipodal grasps in the object frame: positions (n, 3) m (the TCP), quaternions (n, 4)
    (w, x, y, z), contacts (n, 2, 3) m (p1 at -y, p2 at +y), normals (n, 2, 3) (outward, unit),
    widths (n,) m."""

    positions: np.ndarray
    quaternions: np.ndarray
    contacts: np.ndarray
    normals: np.ndarray
    widths: np.ndarray


def ray_exits(
    mesh: trimesh.Trimesh, origins: np.ndarray, directions: np.ndarray, skip: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The nearest crossing of each ray (origins (m, 3), unit directions (m, 3)) with the mesh's
    triangles, the ray's own face `skip` (m,) excepted (Moller-Trumbore, every triangle):
    distances (m,) in metres (inf: none) and face indices (m,) (-1: none)."""
    tri = mesh.triangles  # (F, 3, 3)
    a, e1, e2 = tri[:, 0], tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    dist = np.full(len(origins), np.inf)
    face = np.full(len(origins), -1)
    chunk = max(1, 2_000_000 // max(len(tri), 1))
    for s in range(0, len(origins), chunk):
        o, d = origins[s : s + chunk, None, :], directions[s : s + chunk, None, :]
        pv = np.cross(d, e2)  # (c, F, 3)
        det = np.einsum("cfk,fk->cf", pv, e1)
        ok = np.abs(det) > 1e-15
        inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        tv = o - a
        u = np.einsum("cfk,cfk->cf", tv, pv) * inv
        qv = np.cross(tv, e1)
        v = np.einsum("cfk,cfk->cf", np.broadcast_to(d, qv.shape), qv) * inv
        t = np.einsum("cfk,fk->cf", qv, e2) * inv
        hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 1e-9)
        hit[np.arange(hit.shape[0]), skip[s : s + chunk]] = False
        t = np.where(hit, t, np.inf)
        k = np.argmin(t, axis=1)
        best = t[np.arange(len(k)), k]
        dist[s : s + chunk] = best
        face[s : s + chunk] = np.where(np.isfinite(best), k, -1)
    return dist, face


def finger_boxes(
    half_width: np.ndarray, gripper: GripperSection, pregrasp: float, margin: float = 0.0
) -> np.ndarray:
    """The gripper's swept boxes (b, K, 2, 3) in the TCP frame, metres, for grasps of pad
    half-gap `half_width` (b,) at closing: each finger part swept from open (max_opening / 2)
    to closed, and again swept back along -z by `pregrasp` while open; the housing swept back.
    `margin` (m) grows every box on every side but the fingers' inner faces (towards y = 0)."""
    q_open = gripper.max_opening / 2.0
    q_shut = np.asarray(half_width, float) + _CONTACT_CLEARANCE
    boxes = []
    for lo, hi in _FINGER_PARTS:
        lo, hi = np.array(lo), np.array(hi)
        for sweep in ("close", "approach"):
            b_lo = np.broadcast_to(lo, (len(q_shut), 3)).copy()
            b_hi = np.broadcast_to(hi, (len(q_shut), 3)).copy()
            b_lo[:, 1] += q_shut if sweep == "close" else q_open
            b_hi[:, 1] += q_open
            if sweep == "approach":
                b_lo[:, 2] -= pregrasp
            b_lo[:, [0, 2]] -= margin
            b_hi[:, [0, 1, 2]] += margin
            boxes.append((b_lo, b_hi))
            mirror_lo, mirror_hi = b_lo.copy(), b_hi.copy()
            mirror_lo[:, 1], mirror_hi[:, 1] = -b_hi[:, 1], -b_lo[:, 1]
            boxes.append((mirror_lo, mirror_hi))
    h_lo, h_hi = np.array(_HOUSING[0]), np.array(_HOUSING[1])
    h_lo[2] -= pregrasp
    h_lo, h_hi = h_lo - margin, h_hi + margin
    boxes.append((np.broadcast_to(h_lo, (len(q_shut), 3)), np.broadcast_to(h_hi, (len(q_shut), 3))))
    return np.stack([np.stack(b, axis=1) for b in boxes], axis=1)


def _surface_points(mesh: trimesh.Trimesh, m: int, rng: np.random.Generator):
    """m points uniform on the surface (m, 3), their faces (m,) and outward normals (m, 3)."""
    area = mesh.area_faces
    faces = rng.choice(len(area), size=m, p=area / area.sum())
    r1, r2 = rng.random((2, m))
    s = np.sqrt(r1)
    tri = mesh.triangles[faces]
    pts = (1 - s)[:, None] * tri[:, 0] + (s * (1 - r2))[:, None] * tri[:, 1]
    pts += (s * r2)[:, None] * tri[:, 2]
    return pts, faces, mesh.face_normals[faces]


def _perpendiculars(y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit e1, e2 (m, 3) with (e1, e2, y) right-handed orthonormal, for unit y (m, 3)."""
    ref = np.where(np.abs(y[:, [0]]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    e1 = np.cross(y, ref)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    return e1, np.cross(y, e1)


def _approach_frames(closing: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """TCP rotations (m, 3, 3) (columns x, y, z) with +y = closing (m, 3) and +z = cos(angle) e1
    + sin(angle) e2 (`_perpendiculars`), angle (m,) radians; x = y x z = cos e2 - sin e1."""
    e1, e2 = _perpendiculars(closing)
    c, s = np.cos(angle)[:, None], np.sin(angle)[:, None]
    return np.stack([c * e2 - s * e1, closing, c * e1 + s * e2], axis=2)


def _clear(points, centre, closing, half_width, angles, gripper, pregrasp, margin) -> np.ndarray:
    """(m, T) bool: no surface point (P, 3) lies inside the gripper's swept boxes for the TCP at
    `centre` (m, 3), +y = `closing` (m, 3), pad half-gap `half_width` (m,), and +z turned by
    each of `angles` (m, T) radians (`_approach_frames`), the boxes grown by `margin` m."""
    boxes = finger_boxes(half_width, gripper, pregrasp, margin)  # (m, K, 2, 3)
    lo, hi = boxes[:, :, 0].min(axis=1), boxes[:, :, 1].max(axis=1)  # (m, 3): their union
    y_lo, y_hi = lo[:, 1], hi[:, 1]
    e1, e2 = _perpendiculars(closing)
    hit = np.zeros(angles.shape, bool)
    for s in range(0, len(centre), 64):
        sl = slice(s, s + 64)
        d = points[None] - centre[sl, None]  # (m, P, 3)
        y = np.einsum("mpk,mk->mp", d, closing[sl])
        m, p = np.nonzero((y >= y_lo[sl, None]) & (y <= y_hi[sl, None]))
        if m.size == 0:
            continue
        m = m + s
        a = np.einsum("hk,hk->h", d[m - s, p], e1[m])[:, None]
        b = np.einsum("hk,hk->h", d[m - s, p], e2[m])[:, None]
        c, sn = np.cos(angles[m]), np.sin(angles[m])  # (h, T)
        local = np.stack([c * b - sn * a, np.broadcast_to(y[m - s, p][:, None], c.shape),
                          c * a + sn * b], axis=2)  # (h, T, 3)  # fmt: skip
        near = np.all((local >= lo[m, None]) & (local <= hi[m, None]), axis=2)  # (h, T)
        h, t = np.nonzero(near)
        box, pt = boxes[m[h]], local[h, t][:, None, :]  # (g, K, 2, 3), (g, 1, 3)
        inside = np.all((pt >= box[:, :, 0]) & (pt <= box[:, :, 1]), axis=2).any(axis=1)
        np.logical_or.at(hit, (m[h], t), inside)
    return ~hit


def antipodal_grasps(
    obj: ObjectModel,
    gripper: GripperSection,
    n: int,
    rng: np.random.Generator,
    *,
    pregrasp_distance: float = 0.05,
    min_width: float = 0.002,
    stroke_margin: float = 0.004,
    approach_tries: int = 8,
    clearance_spacing: float = 0.004,
    max_rounds: int = 20,
) -> TeacherGrasps:
    """n antipodal grasps of `obj` for `gripper` (module docstring), drawn with `rng`.

    Widths in [min_width, max_opening - stroke_margin] m; pregrasp_distance: m. Candidates come
    in rounds of 4 n surface points; after `max_rounds` rounds the grasps found so far are
    returned (fewer than n), and none at all is a GraspexpError (the object is too large for
    the stroke, or has no parallel faces).
    """
    if n < 1:
        raise GraspexpError(f"--n {n}: the teacher needs at least 1 grasp")
    mesh = obj.mesh
    mu = min(gripper.pad_friction, obj.friction)
    cos_cone = math.cos(math.atan(mu))
    max_width = gripper.max_opening - stroke_margin
    spaced = int(np.clip(mesh.area / clearance_spacing**2, 1000, 50_000))
    points, _, _ = _surface_points(mesh, spaced, rng)
    found: list[tuple[np.ndarray, ...]] = []
    count = 0
    for _ in range(max_rounds):
        p1, f1, n1 = _surface_points(mesh, 4 * n, rng)
        u = -n1
        dist, f2 = ray_exits(mesh, p1, u, f1)
        n2 = mesh.face_normals[np.maximum(f2, 0)]
        ok = (f2 >= 0) & (dist >= min_width) & (dist <= max_width)
        ok &= np.einsum("ij,ij->i", u, n2) >= cos_cone
        p1, n1, u, n2, w = p1[ok], n1[ok], u[ok], n2[ok], dist[ok]
        p2 = p1 + w[:, None] * u
        centre = 0.5 * (p1 + p2)
        angle = np.full(len(w), np.nan)
        todo = np.arange(len(w))
        for _ in range(approach_tries):
            if todo.size == 0:
                break
            trial = rng.uniform(0.0, 2.0 * math.pi, (todo.size, 1))
            clear = _clear(points, centre[todo], u[todo], w[todo] / 2, trial, gripper,
                           pregrasp_distance, clearance_spacing / 2)[:, 0]  # fmt: skip
            angle[todo[clear]] = trial[clear, 0]
            todo = todo[~clear]
        keep = np.isfinite(angle)
        rot = _approach_frames(u[keep], angle[keep])
        contacts = np.stack([p1, p2], axis=1)[keep]
        normals = np.stack([n1, n2], axis=1)[keep]
        found.append((centre[keep], se3.matrix_to_quat(rot), contacts, normals, w[keep]))
        count += int(keep.sum())
        if count >= n:
            break
    if count == 0:
        raise GraspexpError(
            f"{obj.name}: no antipodal grasp found: no pair of opposed faces within the "
            f"{1000 * max_width:.0f} mm stroke and the friction cone (mu = {mu:g}) that the "
            "gripper can reach"
        )
    parts = [np.concatenate(a)[:n] for a in zip(*found, strict=True)]
    return TeacherGrasps(*parts)


def teacher_density_file(obj: str, config, seed: int, n: int) -> tuple[bytes, bytes, int]:
    """The teacher grasps of `obj` (a name or a YAML path; `antipodal_grasps`, n asked, drawn
    with `seed`; `config` a RunConfig)
    and their density (density_from_grasps, experiment.yaml's bandwidths), built here: the
    bytes of grasps.csv and of the density's .npz, and how many grasps were found (fewer than
    n when the teacher ran out of rounds); what a task on another node sends back."""
    platform, dens = config.platform, config.experiment.density
    model = load_object(obj)
    g = antipodal_grasps(model, platform.gripper, n, np.random.default_rng(seed),
                         pregrasp_distance=platform.motion.pregrasp_distance)  # fmt: skip
    with tempfile.TemporaryDirectory(prefix="graspexp-teacher-") as tmp:
        grasps = write_grasps(Path(tmp) / "grasps.csv", g.positions, g.quaternions)
        # from the file as written: `graspexp density from-grasps grasps.csv` gives the same
        h = density_from_grasps(read_grasps(grasps), model.symmetries,
                                position_bandwidth=dens.position_bandwidth,
                                orientation_bandwidth=dens.orientation_bandwidth)  # fmt: skip
        return grasps.read_bytes(), h.save(Path(tmp) / "teacher.npz").read_bytes(), len(g.widths)
