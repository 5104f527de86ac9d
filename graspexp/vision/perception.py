"""One-call perception for the experiment: render the stereo pair, extract the 3-D edge
descriptors, estimate the object's pose; and the object's initial grasp density.

    from graspexp.vision import Perception
    perception = Perception(obj, scene)          # loads (or acquires and caches) the models
    est = perception.estimate(rng, scene.data)   # PoseEstimate: ok, pose, score, reason, timing
    h = perception.initial_density(rng)          # GraspDensity of edge grasps (object frame)

Perception reads only the rendered images and the rig's calibration of `scene`; the visual
models are prior knowledge acquired once per object (and cached in assets/objects/visual/).
A real rig's imperfections are given to it: `noise` (vision/image_noise.py) is added to every
image it takes, `calibration_error` (vision/calibration_error.py) makes the calibration it
works with (`calibration`) differ from the cameras'; without them it is the exact rig.
"""

from __future__ import annotations

import time
from pathlib import Path

import mujoco
import numpy as np

from graspexp.scene import build_scene
from graspexp.vision.calibration_error import CalibrationError
from graspexp.vision.camera import StereoCalibration, StereoCamera
from graspexp.vision.descriptors import Descriptors
from graspexp.vision.edges import EdgeParams
from graspexp.vision.image_noise import ImageNoise
from graspexp.vision.initial import initial_density
from graspexp.vision.model import (
    MODEL_DIR,
    ModelParams,
    ViewModel,
    ViewModelParams,
    view_model,
    visual_model,
)
from graspexp.vision.pose import PoseEstimate, PoseEstimator
from graspexp.vision.pose_params import PoseParams
from graspexp.vision.rig import extract_rig
from graspexp.vision.stereo_edges import StereoEdges

__all__ = ["Perception", "View", "initial_density_for"]


class View:
    """What one view of the rig gave: the images (left, right and, on a trinocular rig, top),
    the descriptors (world) of both pairs (vision/rig.py) and the left-right 2-D edges."""

    def __init__(self, images, descriptors: Descriptors, edges: StereoEdges) -> None:
        self.images = tuple(images)
        self.left, self.right = self.images[0], self.images[1]
        self.descriptors, self.edges = descriptors, edges


class Perception:
    """Pose estimation of `obj` (objects.ObjectModel) in `scene` (scene.Scene, or anything with
    `model` and `data` holding the stereo rig and the object's free joint).

    cache_dir: where the visual models are cached (None: acquired every time). noise: the
    cameras' temporal noise (None: noise-free images); calibration_error: the errors of the
    calibration perception believes (None: exact).
    """

    def __init__(
        self,
        obj,
        scene,
        *,
        width: int | None = None,
        height: int | None = None,
        edge_params: EdgeParams = EdgeParams(),
        view_params: ViewModelParams = ViewModelParams(),
        pose_params: PoseParams = PoseParams(),
        cache_dir: str | Path | None = MODEL_DIR,
        noise: ImageNoise | None = None,
        calibration_error: CalibrationError | None = None,
    ) -> None:
        self.obj = obj
        self.model: mujoco.MjModel = scene.model
        self.data: mujoco.MjData = scene.data
        cams = getattr(getattr(scene, "platform", None), "cameras", None)
        w = width or (cams.width if cams is not None else 640)
        h = height or (cams.height if cams is not None else 480)
        self.camera = StereoCamera(self.model, self.data, w, h)
        self.noise = noise
        self.calibration_error = calibration_error
        exact = self.camera.calibration
        believed = exact if calibration_error is None else calibration_error.believed(exact)
        self._calibration = believed
        self.vertical = self.camera.vertical  # the left-top pair's (quarter turned) or None
        if calibration_error is not None and self.camera.top_calibration is not None:
            self.vertical = calibration_error.believed_vertical(exact, self.camera.top_calibration)
        self.edge_params = edge_params
        self.view_params = view_params
        self.pose_params = pose_params
        self.cache_dir = cache_dir
        self._estimator: PoseEstimator | None = None

    @property
    def estimator(self) -> PoseEstimator:
        """The pose estimator; its view-aware model is loaded (or acquired) on first use."""
        if self._estimator is None:
            # Acquired (or found in the cache) with the exact, noise-free rig: the visual model
            # is prior knowledge from its own rig (see vision/calibration_error.py).
            vm: ViewModel = view_model(
                self.obj,
                self.model,
                self.data,
                self.view_params,
                self.edge_params,
                camera=self.camera,
                cache_dir=self.cache_dir,
            )
            self._estimator = PoseEstimator(vm, self.calibration, self.pose_params, self.vertical)
        return self._estimator

    @property
    def calibration(self) -> StereoCalibration:
        """The calibration perception works with (the exact one without calibration_error)."""
        return self._calibration

    def capture(
        self,
        data: mujoco.MjData | None = None,
        rng: np.random.Generator | None = None,
        top: bool = True,
    ) -> tuple[np.ndarray, ...]:
        """The images (RGB uint8 each: left, right and, on a trinocular rig with `top`, top)
        the cameras take of data (None: the scene's): the renders, with the cameras' noise
        drawn from rng when the rig has noise."""
        d = self.data if data is None else data
        images = self.camera.render_all(d) if top else self.camera.render(d)
        if self.noise is None:
            return images
        if rng is None:
            raise ValueError("a camera with noise needs an rng to take an image")
        return tuple(self.noise.apply(img, rng) for img in images)

    def capture_top(
        self, data: mujoco.MjData | None = None, rng: np.random.Generator | None = None
    ) -> tuple[np.ndarray, ...]:
        """The top camera's image alone, as a 1-tuple (empty without a top camera), taken as
        `capture` takes its images: for a caller that looked at the pair first."""
        if self.camera.top is None:
            return ()
        img = self.camera.render_top(self.data if data is None else data)
        if self.noise is None:
            return (img,)
        if rng is None:
            raise ValueError("a camera with noise needs an rng to take an image")
        return (self.noise.apply(img, rng),)

    def look(
        self, data: mujoco.MjData | None = None, rng: np.random.Generator | None = None
    ) -> tuple[View, dict]:
        """Take and extract one stereo view (rng: the cameras' noise, see `capture`); returns
        it and the timings (s)."""
        t0 = time.perf_counter()
        images = self.capture(data, rng)
        t1 = time.perf_counter()
        view = self.view(*images)
        t2 = time.perf_counter()
        return view, {"render": t1 - t0, "extract": t2 - t1}

    def view(self, *images: np.ndarray) -> View:
        """The View (descriptors and 2-D edges) of the rig's images (left, right[, top]; RGB
        uint8 each)."""
        desc, edges = extract_rig(
            self.calibration, self.vertical, images, self.edge_params, floor=0.0
        )
        return View(images, desc, edges)

    def estimate_view(
        self, view: View, rng: np.random.Generator, prior: PoseEstimate | None = None
    ) -> PoseEstimate:
        """The pose in a View; rng: see `PoseEstimator.estimate`; `prior`: an earlier estimate
        to try first (see `PoseEstimator.estimate`)."""
        t0 = time.perf_counter()
        est = self.estimator.estimate(view.descriptors, view.edges, rng, prior)
        return est.with_timing(pose=time.perf_counter() - t0)

    def estimate(self, rng: np.random.Generator, data: mujoco.MjData | None = None) -> PoseEstimate:
        """object_to_world from one stereo view of the current state of data (None: the
        scene's) (`ok` False: failed); rng: see `PoseEstimator.estimate` (and the cameras'
        noise)."""
        view, timing = self.look(data, rng)
        return self.estimate_view(view, rng).with_timing(**timing)

    def visual_model(self, params: ModelParams = ModelParams()) -> Descriptors:
        """The object's accumulated visual model (object frame), for pictures and densities."""
        return visual_model(
            self.obj,
            self.model,
            self.data,
            params,
            self.edge_params,
            camera=self.camera,
            cache_dir=self.cache_dir,
        )

    def initial_density(self, rng: np.random.Generator, per_descriptor: int = 8, **bandwidths):
        """The initial density h (GraspDensity, object frame) from the visual model's edges."""
        return initial_density(self.visual_model(), rng, per_descriptor, **bandwidths)

    def close(self) -> None:
        self.camera.close()

    def __enter__(self) -> Perception:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def initial_density_for(obj, rng: np.random.Generator, per_descriptor: int = 8, **bandwidths):
    """The initial density of `obj` (GraspDensity, object frame), building the platform scene
    to acquire (or to key the cache of) its visual model."""

    scene = build_scene(obj)
    try:
        with Perception(obj, scene) as p:
            return p.initial_density(rng, per_descriptor, **bandwidths)
    finally:
        scene.close()
