# Toy pan (paper, Figure 10): a disk with a rim and a long handle.
# Frame: origin at the centre of the disk's underside, z normal to the disk (out of the pan),
# y along the handle. Lengths in metres.
name: pan
shape: pan
dimensions:
  disk_diameter: 0.16
  bottom_thickness: 0.004
  rim_height: 0.025
  wall_thickness: 0.004
  handle_length: 0.14    # beyond the rim
  handle_width: 0.020
  handle_thickness: 0.012
  handle_top: 0.025      # height of the handle's top face (flush with the rim)
  sections: 64           # polygon sides of the disk and rim
mass: 0.15               # kg
friction: 1.0
rgba: [0.85, 0.12, 0.10, 1.0]   # red
symmetries: []           # only the identity: the handle breaks every rotation
coacd: {threshold: 0.02, max_convex_hull: 32, seed: 0, max_vertices: 128}  # 128: the bottom disk whole
