# A user's object: a closed bottle (solid of revolution, 32 sides), symmetric about its axis.
mesh: bottle.stl
mass: 0.15               # kg
rgba: [0.10, 0.45, 0.80, 1.0]
symmetries:
  - {axis: [0, 0, 1], angle_deg: 45}    # the 32-sided profile maps onto itself every 11.25 deg
