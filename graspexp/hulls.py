"""Convex decomposition of object meshes (coacd) into the pieces MuJoCo collides, and its cache.

The pieces are closed convex hulls in the mesh's frame (the object frame), in metres, each of
at most `CoacdConfig.max_vertices` vertices. coacd takes seconds, so they are cached under
assets/objects/hulls/<name>-<key>.npz, the key (`hull_cache_key`) a hash of the mesh
(vertices and faces) and of every coacd parameter but its time limit: changing either
recomputes, nothing else does. The caches of the shipped objects are committed.

coacd runs in a child process, stopped after `CoacdConfig.time_limit_s` (MeshError with the
remedy), with a spinner on a terminal. A mesh that is not watertight (a scan with gaps, a
surface with fins: what `meshes.read_mesh` could not close) is remeshed first by coacd's own
manifold preprocessing (`preprocess_mode: auto` means on for it), whose voxel grid of
`preprocess_resolution` cells gives the open surface a wall about one cell thick. A remeshed
surface is thin-walled and concave, which coacd's defaults decompose in many minutes: for it,
the keys the YAML leaves out take OPEN_MESH_DEFAULTS (a coarser grid and fewer, coarser
pieces; about a minute for a mug), and the cache key covers the parameters in effect.
"""

from __future__ import annotations

import hashlib
import json
import multiprocessing
import warnings
from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial import ConvexHull

from graspexp.asset_cache import atomic_savez
from graspexp.errors import MeshError
from graspexp.object_config import CoacdConfig
from graspexp.run_progress import step_progress

__all__ = ["convex_decomposition", "hull_cache_key", "union_inertia"]

MIN_HULL_VOLUME = 1e-10  # m^3: coacd pieces smaller than this are dropped
HULL_CACHE_VERSION = 1  # bump when the hull post-processing changes
NOT_KEYED = {"time_limit_s"}  # CoacdConfig keys that do not change the hulls
#: CoacdConfig defaults for a mesh that is not watertight (keys its YAML does not set).
OPEN_MESH_DEFAULTS = {"preprocess_resolution": 30, "threshold": 0.05, "mcts_iterations": 60,
                      "max_convex_hull": 16}  # fmt: skip


def effective_params(mesh: trimesh.Trimesh, params: CoacdConfig) -> CoacdConfig:
    """The parameters coacd runs with: `params`, and for a mesh that is not watertight
    OPEN_MESH_DEFAULTS in place of the keys not set explicitly (`model_fields_set`)."""
    if mesh.is_watertight:
        return params
    unset = {k: v for k, v in OPEN_MESH_DEFAULTS.items() if k not in params.model_fields_set}
    return params.model_copy(update=unset)


def _keyed(params: CoacdConfig) -> dict:
    return params.model_dump(exclude=NOT_KEYED)


def hull_cache_key(mesh: trimesh.Trimesh, params: CoacdConfig) -> str:
    """Hex digest (16 chars) over the mesh's vertices and faces and every coacd parameter
    (but `time_limit_s`)."""
    h = hashlib.sha256(f"graspexp-hulls-{HULL_CACHE_VERSION}".encode())
    h.update(np.ascontiguousarray(mesh.vertices, dtype="<f8").tobytes())
    h.update(np.ascontiguousarray(mesh.faces, dtype="<i8").tobytes())
    h.update(json.dumps(_keyed(params), sort_keys=True).encode())
    return h.hexdigest()[:16]


def convex_decomposition(
    mesh: trimesh.Trimesh,
    params: CoacdConfig,
    *,
    name: str,
    cache_dir: str | Path,
    progress: bool | None = None,
) -> tuple[trimesh.Trimesh, ...]:
    """Convex pieces covering `mesh` (same frame), read from `cache_dir` or computed by coacd.

    The cache file is `<name>-<hull_cache_key>.npz`; any file with that key is reused,
    whatever its name. Each piece is a closed convex hull of at most `params.max_vertices`
    vertices; `params` as `effective_params` makes them for the mesh. `progress`: the spinner
    while coacd runs (None: on a terminal). MeshError when
    coacd runs past `params.time_limit_s`, fails, or gives no solid piece.
    """
    cache_dir = Path(cache_dir)
    params = effective_params(mesh, params)
    key = hull_cache_key(mesh, params)
    for file in sorted(cache_dir.glob(f"*-{key}.npz")):
        try:
            return _read_hulls(file)
        except (OSError, KeyError, ValueError) as exc:
            warnings.warn(f"{file}: unreadable hull cache ({exc}); recomputing", stacklevel=2)
    hulls = _run_coacd(mesh, params, name, progress)
    vertices = [np.asarray(h.vertices, dtype=np.float64) for h in hulls]
    faces = [np.asarray(h.faces, dtype=np.int64) for h in hulls]
    atomic_savez(
        cache_dir / f"{name}-{key}.npz",
        vertices=np.concatenate(vertices),
        faces=np.concatenate(faces),
        vertex_counts=np.array([len(v) for v in vertices]),
        face_counts=np.array([len(f) for f in faces]),
        params=np.array(json.dumps(_keyed(params), sort_keys=True)),
    )
    return hulls


def _read_hulls(file: Path) -> tuple[trimesh.Trimesh, ...]:
    with np.load(file) as data:
        v_split = np.cumsum(data["vertex_counts"])[:-1]
        f_split = np.cumsum(data["face_counts"])[:-1]
        vs = np.split(data["vertices"], v_split)
        fs = np.split(data["faces"], f_split)
    if not vs or any(len(v) < 4 or len(f) < 4 for v, f in zip(vs, fs, strict=True)):
        raise ValueError("empty or degenerate hull")
    return tuple(trimesh.Trimesh(v, f, process=False) for v, f in zip(vs, fs, strict=True))


def coacd_options(mesh: trimesh.Trimesh, params: CoacdConfig) -> dict:
    """coacd.run_coacd's keywords for `mesh`: the config's, `preprocess_mode` auto made on
    for a mesh that is not watertight (coacd's own check lets some open meshes through to a
    decomposition of many minutes); the rest as configured."""
    options = _keyed(params)
    options.pop("max_vertices")
    if options["preprocess_mode"] == "auto" and not mesh.is_watertight:
        options["preprocess_mode"] = "on"
    # coacd's own `decimate` flattens thin pieces (a pan's bottom); _reduce_hull does it safely.
    options["decimate"] = False
    return options


def _coacd_parts(vertices: np.ndarray, faces: np.ndarray, options: dict) -> list:
    import coacd  # imported only when the hull cache misses

    coacd.set_log_level("error")
    parts = coacd.run_coacd(coacd.Mesh(vertices, faces), **options)
    return [(np.asarray(v, float), np.asarray(f, np.int64)) for v, f in parts]


def _coacd_child(conn, vertices, faces, options) -> None:
    try:
        conn.send(("ok", _coacd_parts(vertices, faces, options)))
    except Exception as exc:  # coacd raises RuntimeError and others on bad input
        conn.send(("error", f"{type(exc).__name__}: {exc}"))
    finally:
        conn.close()


def _bounded_coacd(mesh: trimesh.Trimesh, params: CoacdConfig, name: str, progress) -> list:
    """coacd's pieces [(vertices, faces)] computed in a child process, stopped after
    `params.time_limit_s` s (in this process, unbounded, inside a daemonic worker)."""
    vertices = np.asarray(mesh.vertices, float)
    faces = np.asarray(mesh.faces, np.int32)
    options = coacd_options(mesh, params)
    limit = params.time_limit_s
    label = f"{name}: convex decomposition (coacd{', remeshed' if not mesh.is_watertight else ''})"
    if multiprocessing.current_process().daemon:
        with step_progress(label, progress):
            return _coacd_parts(vertices, faces, options)
    ctx = multiprocessing.get_context("fork")  # no re-import; coacd has not run in this process
    recv, send = ctx.Pipe(duplex=False)
    child = ctx.Process(target=_coacd_child, args=(send, vertices, faces, options), daemon=True)
    child.start()
    send.close()
    try:
        with step_progress(label, progress, limit_s=limit):
            if not recv.poll(limit):
                raise MeshError(_too_slow(mesh, params, name))
            try:
                status, payload = recv.recv()
            except EOFError:
                status, payload = "error", f"coacd exited with status {child.exitcode}"
    finally:
        if child.is_alive():
            child.kill()
        child.join()
        recv.close()
    if status != "ok":
        raise MeshError(f"{name}: the convex decomposition failed ({payload})")
    return payload


def _too_slow(mesh: trimesh.Trimesh, params: CoacdConfig, name: str) -> str:
    open_mesh = "" if mesh.is_watertight else " on a mesh that is not watertight"
    return (
        f"{name}: the convex decomposition (coacd) ran past coacd.time_limit_s = "
        f"{params.time_limit_s:g} s{open_mesh}: close the mesh (walls with a thickness, no "
        "gaps), or make the decomposition coarser in the object's YAML (for example coacd: "
        f"{{threshold: {max(0.05, 2 * params.threshold):g}, preprocess_resolution: "
        f"{max(10, min(30, int(0.7 * params.preprocess_resolution)))}, mcts_iterations: "
        f"{max(1, min(60, params.mcts_iterations // 2))}}}), or raise coacd.time_limit_s"
    )


def _run_coacd(
    mesh: trimesh.Trimesh, params: CoacdConfig, name: str, progress: bool | None = None
) -> tuple[trimesh.Trimesh, ...]:
    max_vertices = params.max_vertices
    parts = _bounded_coacd(mesh, params, name, progress)
    hulls = []
    for vertices, _faces in parts:
        if len(vertices) < 4:
            continue
        try:
            hull = trimesh.convex.convex_hull(np.asarray(vertices, float))
        except Exception:  # qhull: flat or degenerate piece
            continue
        if hull.volume < MIN_HULL_VOLUME:
            continue
        hulls.append(_reduce_hull(hull, max_vertices))
    if not hulls:
        raise MeshError(f"{name}: the convex decomposition gave no solid piece")
    return tuple(hulls)


def _reduce_hull(hull: trimesh.Trimesh, max_vertices: int) -> trimesh.Trimesh:
    """A convex polytope of at most `max_vertices` vertices that contains `hull`.

    Keeps a farthest-point subset of the vertices, then scales the subset's hull about its
    mean c by the least factor s >= 1 that puts every original vertex v inside: s is the
    largest gauge max_i n_i·(v - c) / e_i, with face planes n_i·(x - c) = e_i of the
    subset's hull. Cheap, and it only inflates (by a few per cent for a disk halved from
    128 to 64 vertices); a curved part that matters gets a larger `max_vertices` instead.
    """
    v = np.asarray(hull.vertices, dtype=float)
    if len(v) <= max_vertices:
        return hull
    centre = v.mean(axis=0)
    pick = [int(np.argmax(np.linalg.norm(v - centre, axis=1)))]
    dist = np.linalg.norm(v - v[pick[0]], axis=1)
    while len(pick) < max_vertices:
        k = int(np.argmax(dist))
        pick.append(k)
        dist = np.minimum(dist, np.linalg.norm(v - v[k], axis=1))
    sub = v[pick]
    inside = sub.mean(axis=0)
    eq = ConvexHull(sub).equations  # n·x + b <= 0 inside
    n, e = eq[:, :3], -eq[:, 3] - eq[:, :3] @ inside
    scale = max(1.0, float((((v - inside) @ n.T) / e).max()) * (1.0 + 1e-9))
    return trimesh.convex.convex_hull(inside + scale * (sub - inside))


def union_inertia(hulls) -> tuple[float, np.ndarray, np.ndarray]:
    """Volume (m^3), centre of mass (3,) and inertia about it (3, 3) per unit density of the
    union of convex hulls (trimesh meshes; overlaps counted twice, coacd's pieces barely
    overlap); a volume of 0 (and zeros) when the hulls have none."""
    volume = 0.0
    first = np.zeros(3)
    second = np.zeros((3, 3))  # integral of x x^T about the origin
    for h in hulls:
        v = float(abs(h.volume))
        if v <= 0.0:
            continue
        c = np.asarray(h.center_mass, dtype=float)
        # trimesh's moment_inertia is about the centre of mass at density 1 (h.density).
        inertia_c = np.asarray(h.moment_inertia, dtype=float) / float(h.density)
        # I = tr(S) 1 - S with S = integral of x x^T about the centroid.
        cov_c = 0.5 * np.trace(inertia_c) * np.eye(3) - inertia_c
        volume += v
        first += v * c
        second += cov_c + v * np.outer(c, c)
    if volume <= 0.0:
        return 0.0, np.zeros(3), np.zeros((3, 3))
    com = first / volume
    cov = second - volume * np.outer(com, com)
    inertia = np.trace(cov) * np.eye(3) - cov
    return volume, com, inertia
