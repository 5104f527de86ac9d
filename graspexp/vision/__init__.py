"""Vision: stereo rendering and calibration, 3-D edge descriptors, the object's visual model,
6-D pose estimation and initial grasp densities (paper §4.3 and §5).

Perception sees only rendered images and the rig's calibration, never the simulator state.
"""
