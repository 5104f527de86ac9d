"""The object configs (configs/objects/*.yaml): the paper's three generated shapes by their
dimensions, or a user's mesh; mass, friction, colour, symmetries and convex decomposition."""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from pydantic import Field, ValidationError, ValidationInfo, field_validator, model_validator
from pydantic_core import PydanticCustomError

from graspexp.config import Frozen, Length, UnitFloat


class PanDimensions(Frozen):
    """Toy pan (metres): a disk with a rim and a straight handle along +y.

    Object frame: origin at the centre of the disk's underside, z normal to the disk and
    pointing out of the pan's inside, y along the handle.
    """

    disk_diameter: Length = 0.16
    bottom_thickness: Length = 0.004
    rim_height: Length = 0.025
    wall_thickness: Length = 0.004
    handle_length: Length = 0.14
    handle_width: Length = 0.020
    handle_thickness: Length = 0.012
    handle_top: Length = 0.025
    sections: Annotated[int, Field(ge=8, le=256)] = 64

    @model_validator(mode="after")
    def _consistent(self) -> PanDimensions:
        if 2.0 * self.wall_thickness >= self.disk_diameter:
            raise ValueError("wall_thickness must be less than half of disk_diameter")
        if self.bottom_thickness >= self.rim_height:
            raise ValueError("bottom_thickness must be less than rim_height")
        if self.handle_thickness > self.handle_top:
            raise ValueError("handle_thickness must not exceed handle_top")
        if self.handle_width >= self.disk_diameter - 2.0 * self.wall_thickness:
            raise ValueError("handle_width must be less than the inner diameter")
        return self


class KnifeDimensions(Frozen):
    """Knife (metres): a box handle along -y and a thin blade along +y, both centred on z = 0.

    Object frame: origin where the blade meets the handle, y along the knife (towards the
    tip), x parallel to the blade plane (the blade is thin along z).
    """

    handle_length: Length = 0.10
    handle_width: Length = 0.020
    handle_thickness: Length = 0.015
    blade_length: Length = 0.14
    blade_width: Length = 0.025
    blade_thickness: Length = 0.0025
    tip_length: Length = 0.03
    tip_width: Annotated[float, Field(ge=0.0, le=1.0)] = 0.004

    @model_validator(mode="after")
    def _consistent(self) -> KnifeDimensions:
        if self.tip_length >= self.blade_length:
            raise ValueError("tip_length must be less than blade_length")
        if self.tip_width > self.blade_width:
            raise ValueError("tip_width must not exceed blade_width")
        return self


class BasketDimensions(Frozen):
    """Basket (metres): a rectangular open box and a handle arching over it along y.

    Object frame: origin at the centre of the bottom's underside, z up through the opening,
    x along `length`, y along `width` (the handle spans y).
    """

    length: Length = 0.16
    width: Length = 0.12
    height: Length = 0.08
    wall_thickness: Length = 0.005
    bottom_thickness: Length = 0.005
    handle_height: Length = 0.15
    handle_thickness: Length = 0.010
    handle_segments: Annotated[int, Field(ge=4, le=128)] = 24

    @model_validator(mode="after")
    def _consistent(self) -> BasketDimensions:
        if 2.0 * self.wall_thickness >= min(self.length, self.width):
            raise ValueError("wall_thickness must be less than half of length and width")
        if self.bottom_thickness >= self.height:
            raise ValueError("bottom_thickness must be less than height")
        if self.handle_height < self.height + 2.0 * self.handle_thickness:
            raise ValueError("handle_height must exceed height by two handle_thickness")
        if self.handle_thickness >= self.length:
            raise ValueError("handle_thickness must be less than length")
        return self


DIMENSION_MODELS: dict[str, type[Frozen]] = {
    "pan": PanDimensions,
    "knife": KnifeDimensions,
    "basket": BasketDimensions,
}


class SymmetryConfig(Frozen):
    """A rotation (axis in the object frame, angle in degrees) that maps the object onto itself."""

    axis: tuple[float, float, float]
    angle_deg: float

    @property
    def angle(self) -> float:
        """The rotation angle (rad)."""
        return math.radians(self.angle_deg)

    @field_validator("axis")
    @classmethod
    def _nonzero(cls, v: tuple[float, float, float]) -> tuple[float, float, float]:
        if sum(c * c for c in v) < 1e-12:
            raise ValueError("axis must be a non-zero vector")
        return v


class CoacdConfig(Frozen):
    """Parameters of the coacd convex decomposition (see coacd.run_coacd) and of the hulls kept.

    Every key but `time_limit_s` is part of the hull cache key: changing one recomputes the
    hulls. `max_vertices` caps each hull's vertex count (graspexp's own reduction, not coacd's
    `decimate`, which flattens thin parts). `preprocess_mode: auto` remeshes a mesh that is
    not watertight (coacd's manifold preprocessing, a voxel grid of `preprocess_resolution`
    cells across); `time_limit_s` bounds coacd's run (seconds; MeshError beyond it).
    """

    threshold: Annotated[float, Field(gt=0.0, le=1.0)] = 0.03
    max_convex_hull: Annotated[int, Field(ge=-1)] = 24
    preprocess_mode: Literal["auto", "on", "off"] = "auto"
    preprocess_resolution: Annotated[int, Field(ge=10, le=1000)] = 50
    resolution: Annotated[int, Field(ge=100, le=100000)] = 2000
    mcts_nodes: Annotated[int, Field(ge=1)] = 20
    mcts_iterations: Annotated[int, Field(ge=1)] = 150
    mcts_max_depth: Annotated[int, Field(ge=1)] = 3
    merge: bool = True
    seed: int = 0
    max_vertices: Annotated[int, Field(ge=8, le=1000)] = 64
    time_limit_s: Annotated[float, Field(gt=0.0)] = 300.0

    @field_validator("max_convex_hull")
    @classmethod
    def _hull_count(cls, v: int) -> int:
        if v == 0:
            raise ValueError("max_convex_hull must be -1 (no limit) or at least 1")
        return v


class ObjectConfig(Frozen):
    """One object: configs/objects/<name>.yaml.

    `shape` picks a generator (pan, knife, basket; their `dimensions` in metres) or `mesh`, a
    mesh file (OBJ, STL, PLY, ...) named relative to the YAML file and multiplied by `scale`
    (0.001 for a file in millimetres). `shape` may be left out when `mesh` is given. `name`
    defaults to the YAML file's stem. Symmetries are listed without the identity.
    """

    name: Annotated[str, Field(pattern=r"^[A-Za-z0-9_][A-Za-z0-9_.-]*$")] | None = None
    shape: Literal["pan", "knife", "basket", "mesh"] | None = None
    dimensions: PanDimensions | KnifeDimensions | BasketDimensions | None = Field(
        default=None, validate_default=True
    )
    mesh: str | None = None
    scale: Annotated[float, Field(gt=0.0)] = 1.0
    mass: Annotated[float, Field(gt=0.0)]
    friction: Annotated[float, Field(gt=0.0)] = 1.0
    rgba: tuple[UnitFloat, UnitFloat, UnitFloat, UnitFloat] = (0.8, 0.2, 0.7, 1.0)
    symmetries: tuple[SymmetryConfig, ...] = ()
    coacd: CoacdConfig = CoacdConfig()

    @model_validator(mode="before")
    @classmethod
    def _default_shape(cls, data: Any) -> Any:
        if isinstance(data, dict) and data.get("shape") is None and data.get("mesh") is not None:
            data = {**data, "shape": "mesh"}
        return data

    @field_validator("dimensions", mode="before")
    @classmethod
    def _dimensions_of_shape(cls, dims: Any, info: ValidationInfo) -> Any:
        shape = info.data.get("shape")
        if shape == "mesh" and dims is not None:
            raise PydanticCustomError(
                "dimensions", "dimensions apply to pan, knife and basket, not to shape 'mesh'"
            )
        model = DIMENSION_MODELS.get(shape or "")
        if model is None or not (dims is None or isinstance(dims, dict)):
            return dims
        try:
            return model.model_validate(dims or {})
        except ValidationError as exc:
            first = exc.errors()[0]
            key = ".".join(str(p) for p in first["loc"])
            msg = first["msg"].removeprefix("Value error, ")
            raise PydanticCustomError(
                "dimensions", "{text}", {"text": f"{key}: {msg}" if key else msg}
            ) from None

    @model_validator(mode="after")
    def _mesh_or_generator(self) -> ObjectConfig:
        def fail(text: str) -> PydanticCustomError:
            return PydanticCustomError("object", text)

        if self.shape is None:
            raise fail("give shape (pan, knife, basket or mesh) or a mesh file (key: mesh)")
        if self.shape == "mesh" and not self.mesh:
            raise fail("shape 'mesh' needs a mesh file (key: mesh)")
        if self.shape != "mesh" and self.mesh is not None:
            raise fail("the mesh key is only for shape 'mesh'; pan, knife, basket are generated")
        return self
