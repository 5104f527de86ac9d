# Basket (paper, Figure 10): an open box with a handle arching over the opening.
# Frame: origin at the centre of the bottom's underside, z up through the opening,
# x along the length, y along the width (the handle spans y). Lengths in metres.
name: basket
shape: basket
dimensions:
  length: 0.16
  width: 0.12
  height: 0.08           # walls
  wall_thickness: 0.005
  bottom_thickness: 0.005
  handle_height: 0.15    # top of the handle above the underside
  handle_thickness: 0.010  # square cross-section
  handle_segments: 24
mass: 0.2                # kg
friction: 1.0
rgba: [0.95, 0.65, 0.05, 1.0]   # amber
symmetries:
  - {axis: [0, 0, 1], angle_deg: 180}   # half turn about the vertical
coacd: {threshold: 0.03, max_convex_hull: 32, seed: 0, max_vertices: 64}
