# A user's object: a closed carton 45 x 60 x 110 mm, origin at the centre of its bottom.
mesh: box.stl
mass: 0.15               # kg
rgba: [0.85, 0.55, 0.20, 1.0]
symmetries:
  - {axis: [0, 0, 1], angle_deg: 180}
