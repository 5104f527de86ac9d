# Knife (paper, Figure 10): a thick handle and a thin blade with a pointed tip.
# Frame: origin where the blade meets the handle, y along the knife (towards the tip),
# x parallel to the blade plane (the blade is thin along z); handle and blade centred on z = 0.
name: knife
shape: knife
dimensions:
  handle_length: 0.10
  handle_width: 0.020
  handle_thickness: 0.015
  blade_length: 0.14
  blade_width: 0.025
  blade_thickness: 0.0025
  tip_length: 0.03       # the blade narrows over its last 30 mm ...
  tip_width: 0.004       # ... to a 4 mm tip
mass: 0.08               # kg
friction: 1.0
rgba: [0.10, 0.30, 0.90, 1.0]   # blue
symmetries:
  - {axis: [0, 1, 0], angle_deg: 180}   # flipped over about its length
coacd: {threshold: 0.03, max_convex_hull: 16, seed: 0, max_vertices: 64}
