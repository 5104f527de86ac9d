# A user's object: an open mug whose mesh is not watertight (zero-thickness walls, a ribbon
# handle sharing the wall's edges), as public models often are. The convex decomposition
# remeshes it first (graspexp/hulls.py). Frame: the file's own, z up, handle along +x.
mesh: mug.stl
mass: 0.2                # kg
rgba: [0.15, 0.55, 0.25, 1.0]
