"""Request schemas of planning: robots, task points, the task document and its options.

They mirror the planner's task document (:mod:`planner.task`). The option models are generated
from the planner's own parameter dataclasses, taking their fields, types, defaults and
descriptions from ``planner.PlanOptions.from_dict({})``, so that a default changed in the planner
is the API's default too. The schemas check shapes and types; the planner then checks meaning
(its errors become 422 responses naming the field and index).
"""

from __future__ import annotations

import dataclasses
import re
import types
import typing
from typing import TYPE_CHECKING, Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, create_model, field_validator, model_validator
from pydantic.json_schema import SkipJsonSchema
from pydantic_core import PydanticCustomError

import planner

__all__ = [
    "CHEAP_OPTIONS",
    "EXAMPLE_AXIS_TASK",
    "EXAMPLE_TASK",
    "EXAMPLE_URDF",
    "GroupIn",
    "JointLimitsIn",
    "OptionsIn",
    "PlanResultDoc",
    "RobotIn",
    "RobotOptions",
    "RobotSpec",
    "StartIn",
    "TaskIn",
    "TaskPointIn",
]

STRICT = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False)
"""Unknown fields, mistyped values ("1" for 1, 1.5 for an int) and NaN/inf are rejected."""

Name = Annotated[str, Field(min_length=1, max_length=128)]
Vector = Annotated[list[float], Field(min_length=1, max_length=64)]
Pair = Annotated[list[float], Field(min_length=2, max_length=2)]
Bound = Annotated[float, Field(gt=0)] | Pair


def _check_urdf_text(v: str | None) -> str | None:
    if v is not None and not v.lstrip().startswith("<"):
        raise ValueError("must be the URDF XML text, starting with '<' (file paths are not read)")
    return v


def _no_urdf_file(send: str) -> PydanticCustomError:
    """The error of a ``urdf_file`` in a request: the API never reads the server's files."""
    return PydanticCustomError(
        "urdf_file_not_accepted",
        f"the API does not read files on the server: it takes {send}; 'urdf_file' is for "
        "task files read by the cycletime CLI and the planner library",
    )


def _urdf_file_field() -> Any:
    """A ``urdf_file`` field that is always refused (an explicit 422 rather than "extra inputs
    are not permitted") and left out of the OpenAPI schema and of dumps."""
    return Field(None, exclude=True)


class JointLimitsIn(BaseModel):
    """Overrides of one joint's limits and friction (SI units; a scalar bound x means [-x, x])."""

    model_config = STRICT

    effort: Bound | None = Field(
        None, description="Torque (N·m) or force (N) limit: x > 0, or [lower < 0, upper > 0]."
    )
    velocity: Bound | None = Field(None, description="Velocity limit, rad/s or m/s.")
    acceleration: Bound | None = Field(None, description="Acceleration limit, rad/s² or m/s².")
    lower: float | None = Field(None, description="Lower position limit, rad or m.")
    upper: float | None = Field(None, description="Upper position limit, rad or m.")
    friction: float | None = Field(None, ge=0, description="Coulomb friction, N·m or N.")
    damping: float | None = Field(None, ge=0, description="Viscous friction, N·m·s/rad.")


class RobotOptions(BaseModel):
    """Load options of a URDF robot: active and locked joints, tool frame, limit overrides."""

    model_config = STRICT

    active_joints: list[Name] | None = Field(
        None, max_length=64, description="Joints to plan with (default: every movable joint)."
    )
    locked_joints: dict[Name, float] | None = Field(
        None, description="Values (rad or m) at which the other movable joints are held."
    )
    tool_frame: Name | None = Field(
        None, description="Frame whose origin is the tool point (default: the last link)."
    )
    limits: dict[Name, JointLimitsIn] | None = Field(
        None, description="Per-joint limit overrides, by joint name."
    )
    tool_offset: dict[Literal["xyz", "rpy"], Annotated[list[float], Field(min_length=3,
                      max_length=3)]] | None = Field(
        None,
        description="The tool centre point relative to tool_frame: {xyz (m), rpy (rad, "
        "fixed-axis roll-pitch-yaw)}; IK, the plan and the export use the offset TCP.",
    )  # fmt: skip


def _no_mesh_file(objects: list[dict[str, Any]] | None, where: str) -> None:
    """Mesh files cannot be read on the server: a mesh object needs a stored mesh's id."""
    for i, obj in enumerate(objects or ()):
        if isinstance(obj, dict) and obj.get("type") == "mesh" and "file" in obj:
            raise PydanticCustomError(
                "mesh_file",
                "{where}[{i}].file: the service does not read files; a mesh needs 'mesh_id', "
                "the id of a stored mesh: upload the STL or OBJ file with POST /v1/meshes "
                "(the answer has its mesh_id)",
                {"where": where, "i": i},
            )


class RobotIn(RobotOptions):
    """A robot to store: URDF text, load options and an optional name."""

    name: Name | None = Field(None, description="A name for the robot (default: the URDF's).")
    urdf: str = Field(
        min_length=1,
        description="The URDF XML text (its meshes are read only from mesh_bundle, and only "
        "the <collision> ones).",
    )
    urdf_file: SkipJsonSchema[Any] = _urdf_file_field()
    mesh_bundle: str | None = Field(
        None,
        min_length=1,
        description="The collision meshes of the URDF: a zip or tar.gz archive, in base64, of "
        "the package folders its package:// paths name (package://pkg/meshes/a.stl is the "
        "archive's pkg/meshes/a.stl). Only STL and OBJ files are extracted; every <collision> "
        "mesh must be one of them. Bounded by CYCLETIME_MAX_BODY_BYTES (the archive), "
        "CYCLETIME_MAX_BUNDLE_FILES, CYCLETIME_MAX_BUNDLE_UNPACKED_BYTES, "
        "CYCLETIME_MAX_BUNDLE_RATIO and CYCLETIME_MAX_MESH_BYTES (each file).",
    )

    _urdf = field_validator("urdf")(_check_urdf_text)

    @field_validator("urdf_file", mode="before")
    @classmethod
    def _urdf_file(cls, v: Any) -> Any:
        raise _no_urdf_file("the URDF text as 'urdf'")


class RobotSpec(RobotOptions):
    """The task's robot: exactly one of ``builtin``, ``urdf`` (with load options) or ``id``."""

    builtin: Name | None = Field(None, description="A built-in robot, e.g. 'arm3'.")
    urdf: str | None = Field(None, min_length=1, description="URDF XML text.")
    id: Name | None = Field(
        None, description="A stored robot (from POST /v1/robots) or 'builtin:<name>'."
    )
    name: Name | None = Field(None, description="Display name.")
    urdf_file: SkipJsonSchema[Any] = _urdf_file_field()
    tool_geometry: list[dict[str, Any]] | None = Field(
        None,
        max_length=64,
        description="Shapes fixed to the tool centre point (the drill, the gun), in its frame: "
        "box (size), sphere (radius), cylinder / capsule (radius, length along z), mesh "
        "(mesh_id: a mesh stored with POST /v1/meshes); each with xyz, rpy (URDF conventions). "
        "Checked against the cell.",
    )
    srdf: str | None = Field(
        None,
        min_length=1,
        max_length=8 * 1024 * 1024,
        description="SRDF text whose <disable_collisions> pairs are not self-checked.",
    )
    package_dirs: SkipJsonSchema[Any] = Field(None, exclude=True)
    srdf_file: SkipJsonSchema[Any] = Field(None, exclude=True)

    _urdf = field_validator("urdf")(_check_urdf_text)

    @field_validator("tool_geometry", mode="after")
    @classmethod
    def _tool_meshes(cls, v: list[dict[str, Any]] | None) -> list[dict[str, Any]] | None:
        _no_mesh_file(v, "robot.tool_geometry")
        return v

    @field_validator("package_dirs", "srdf_file", mode="before")
    @classmethod
    def _server_files(cls, v: Any) -> Any:
        raise PydanticCustomError(
            "server_file",
            "the service does not read files: give the SRDF text as 'srdf'; the collision "
            "meshes of a robot come with it, as the mesh_bundle of POST /v1/robots (then "
            "name the robot by 'id')",
        )

    @field_validator("urdf_file", mode="before")
    @classmethod
    def _urdf_file(cls, v: Any) -> Any:
        raise _no_urdf_file(
            "the URDF text as 'robot.urdf', or the 'id' of a robot stored with POST /v1/robots"
        )

    @model_validator(mode="after")
    def _one_kind(self) -> RobotSpec:
        kinds = [k for k in ("builtin", "urdf", "id") if getattr(self, k) is not None]
        if len(kinds) != 1:
            raise ValueError("give exactly one of 'builtin', 'urdf' or 'id'")
        if self.id is not None and any(
            getattr(self, k) is not None
            for k in ("active_joints", "locked_joints", "tool_frame", "limits")
        ):
            raise ValueError("a stored robot ('id') brings its own load options; omit them")
        return self


class TaskPointIn(BaseModel):
    """One task point: a tool position (m, base frame) or a joint configuration (rad)."""

    model_config = STRICT

    id: Name
    position: Annotated[list[float], Field(min_length=3, max_length=3)] | None = Field(
        None, description="Tool-frame origin [x, y, z] in the base frame, m."
    )
    q: Vector | None = Field(None, description="Joint configuration, rad (m for prismatic).")
    axis: Annotated[list[float], Field(min_length=3, max_length=3)] | None = Field(
        None,
        description="Direction [nx, ny, nz] (base frame; normalized) the tool's approach axis "
        "must point along at this position: into the surface for a hole or a weld. Needed on "
        "robots with more than 3 active joints unless options.tool.orientation is 'free'. "
        "Two points may share a position with different axes (each pose is visited once).",
    )
    spin: Literal["free", "fixed", "range"] | None = Field(
        None,
        description="The rotation about the axis: chosen by the planner ('free', sampled every "
        "options.ik.spin_step_deg), 'fixed' (spin_deg) or bounded ('range', spin_range_deg). "
        "Default: options.tool.spin, or inferred from spin_deg / spin_range_deg.",
    )
    spin_deg: float | None = Field(
        None,
        description="Fixed spin about the axis, deg, from the reference direction (base x "
        "projected onto the plane normal to the axis, or base y when the axis is closer to x).",
    )
    spin_range_deg: Annotated[list[float], Field(min_length=2, max_length=2)] | None = Field(
        None, description="Allowed spins [lo, hi], deg (lo <= hi <= lo + 360)."
    )
    axis_tolerance_deg: float | None = Field(
        None, description="Half-angle of the cone the approach axis may lie in, deg [0, 90]."
    )
    on: Name | None = Field(
        None,
        description="The cell object the point lies on (default: the nearest); the tool may "
        "touch it near the point.",
    )
    dwell_s: float | None = Field(
        None,
        ge=0.0,
        le=3600.0,
        description="Process time at this point, s (default: the task's dwell_s).",
    )
    after: list[Name] | None = Field(
        None,
        max_length=10_000,
        description="Ids of the points visited before this one (not necessarily right before).",
    )

    @model_validator(mode="after")
    def _one_of(self) -> TaskPointIn:
        if (self.position is None) == (self.q is None):
            raise ValueError("give exactly one of 'position' (m) or 'q' (rad)")
        return self


class StartIn(BaseModel):
    """Where the robot starts: a joint configuration, or one of the points (by id)."""

    model_config = STRICT

    q: Vector | None = Field(None, description="Start configuration, rad.")
    point: Name | None = Field(None, description="Id of the point the robot starts at.")

    @model_validator(mode="after")
    def _one_of(self) -> StartIn:
        if (self.q is None) == (self.point is None):
            raise ValueError("give exactly one of 'q' or 'point'")
        return self


# --------------------------------------------------------------------------------------------
# Option models, generated from the planner's dataclasses


def _attribute_docs(doc: str | None) -> dict[str, str]:
    """Descriptions of a numpydoc ``Attributes`` section, by attribute name."""
    out: dict[str, str] = {}
    if not doc or "Attributes\n" not in doc:
        return out
    lines = doc.split("Attributes\n", 1)[1].splitlines()[1:]  # skip the ---- line
    names: list[str] = []
    text: list[str] = []
    base: int | None = None

    def flush() -> None:
        for n in names:
            out[n] = " ".join(text).strip()

    for line in lines:
        if not line.strip():
            continue
        indent = len(line) - len(line.lstrip())
        if base is None:
            base = indent
        if indent < base or re.match(r"^\s*-{3,}\s*$", line):
            break
        if indent == base:
            flush()
            names, text = [n.strip() for n in line.split(",")], []
        else:
            text.append(line.strip())
    flush()
    return out


def _api_type(hint: Any) -> Any:
    """The request type of a parameter field's type hint: tuples are JSON arrays (lists of the
    tuple's length), unions and optionals kept."""
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if origin in (types.UnionType, typing.Union):
        parts = [_api_type(a) for a in args]
        out = parts[0]
        for part in parts[1:]:
            out = out | part
        return out
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return list[_api_type(args[0])]  # type: ignore[misc]
        item = _api_type(args[0]) if len(set(args)) == 1 else Any
        return Annotated[list[item], Field(min_length=len(args), max_length=len(args))]  # type: ignore[valid-type]
    return hint


def _api_default(value: Any) -> Any:
    return [_api_default(v) for v in value] if isinstance(value, tuple) else value


def _model_name(cls: type) -> str:
    """``TransferParams`` -> ``TransferOptions``; ``PlanOptions`` -> ``OptionsIn``."""
    if cls is planner.PlanOptions:
        return "OptionsIn"
    name = cls.__name__
    return name.removesuffix("Params") + "Options" if name.endswith("Params") else name


PARAMS_CLASS: dict[type[BaseModel], type] = {}
"""The planner's parameter dataclass of every generated option model (for the wording of an
unknown key, :func:`unknown_key_message`)."""


def _option_model(cls: type) -> type[BaseModel]:
    """A strict request model of the parameter dataclass ``cls``, generated field by field.

    Names, types, defaults (those of ``cls()``) and descriptions (the numpydoc ``Attributes`` of
    ``cls`` and its bases) are the dataclass's: a field whose type is a dataclass is a nested
    model; a field's ``metadata["accepts"]`` is the type it accepts on input where that is
    wider than the type it holds (``ToolOptions.approach_axis``: a name or a vector).
    """
    hints = typing.get_type_hints(cls)
    docs: dict[str, str] = {}
    for base in reversed(cls.__mro__):
        docs.update(_attribute_docs(base.__doc__))
    defaults = cls()
    fields: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        if f.name.startswith("_") or not f.init:
            continue
        hint = hints[f.name]
        if isinstance(hint, type) and dataclasses.is_dataclass(hint):
            sub = _option_model(hint)
            fields[f.name] = (sub, Field(default_factory=sub, description=docs.get(f.name)))
            continue
        kind = _api_type(f.metadata.get("accepts", hint))
        default = _api_default(getattr(defaults, f.name))
        fields[f.name] = (kind, Field(default=default, description=docs.get(f.name)))
    model: type[BaseModel] = create_model(_model_name(cls), __config__=STRICT, **fields)
    model.__doc__ = (cls.__doc__ or cls.__name__).strip().split("\n\n")[0].replace("\n", " ")
    PARAMS_CLASS[model] = cls
    return model


if TYPE_CHECKING:
    OptionsIn = BaseModel
else:
    OptionsIn = _option_model(planner.PlanOptions)


# --------------------------------------------------------------------------------------------
# The task document

EXAMPLE_URDF = """<?xml version="1.0"?>
<robot name="demo2">
  <link name="base_link"/>
  <joint name="j1" type="revolute">
    <parent link="base_link"/><child link="arm1"/>
    <origin xyz="0 0 0.3"/><axis xyz="0 0 1"/>
    <limit lower="-2.5" upper="2.5" effort="120" velocity="2.5"/>
  </joint>
  <link name="arm1">
    <inertial><origin xyz="0.25 0 0"/><mass value="8"/>
      <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.2" iyz="0" izz="0.2"/></inertial>
  </link>
  <joint name="j2" type="revolute">
    <parent link="arm1"/><child link="arm2"/>
    <origin xyz="0.5 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.0" upper="2.0" effort="60" velocity="3.0"/>
  </joint>
  <link name="arm2">
    <inertial><origin xyz="0.2 0 0"/><mass value="4"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.06" iyz="0" izz="0.06"/></inertial>
  </link>
  <joint name="tool_joint" type="fixed">
    <parent link="arm2"/><child link="tool0"/><origin xyz="0.4 0 0"/>
  </joint>
  <link name="tool0"/>
</robot>
"""
"""A small valid URDF (two revolute joints): the example of ``POST /v1/robots``."""

CHEAP_OPTIONS: dict[str, Any] = {
    "transfer": {"max_evaluations": 40, "search_intervals": 60, "timing": {"n_intervals": 120}}
}

EXAMPLE_TASK: dict[str, Any] = {
    "name": "four holes",
    "robot": {"builtin": "arm3"},
    "points": [
        {"id": "h1", "position": [0.95, -0.2, 0.45]},
        {"id": "h2", "position": [0.95, 0.2, 0.45]},
        {"id": "h3", "position": [0.95, 0.0, 0.65]},
        {"id": "h4", "position": [0.95, 0.2, 0.65]},
    ],
    "start": {"q": [0.0, 0.3, -1.2]},
    "return_to_start": False,
    "dwell_s": 0.0,
    "options": CHEAP_OPTIONS,
}
"""A small, fast, valid task on the built-in arm (the example of ``POST /v1/jobs``)."""

EXAMPLE_AXIS_TASK: dict[str, Any] = {
    "name": "six-axis drilling",
    "robot": {"builtin": "ur5"},
    "points": [
        {"id": "d1", "position": [0.40, -0.10, 0.0], "axis": [0.0, 0.0, -1.0]},
        {"id": "d2", "position": [0.45, 0.05, 0.0], "axis": [0.0, 0.0, -1.0]},
        {"id": "d3", "position": [0.50, -0.05, -0.02], "axis": [0.2, 0.0, -0.98]},
        {"id": "d4", "position": [0.42, 0.12, 0.0], "axis": [0.0, 0.0, -1.0],
         "spin_deg": 90.0},
    ],
    "return_to_start": True,
    "options": {**CHEAP_OPTIONS, "ik": {"spin_step_deg": 90.0}},
}  # fmt: skip
"""A cheap six-axis task: holes with drilling axes on the built-in UR5, spin free (one fixed),
sampled every 90 degrees."""


class GroupIn(BaseModel):
    """A group of points: visited without leaving it (contiguous), or only a named set."""

    model_config = STRICT

    id: Name
    points: list[Name] = Field(min_length=1, description="The ids of the group's points.")
    contiguous: bool = Field(
        True,
        description="True: the order visits every point of the group before leaving it (a point "
        "is in at most one contiguous group); false: the group only names the set, for "
        "group_order.",
    )


class TaskIn(BaseModel):
    """A task document (see the planner): robot, points, start, tour kind, dwell, options."""

    model_config = ConfigDict(
        extra="forbid",
        strict=True,
        allow_inf_nan=False,
        json_schema_extra={"examples": [EXAMPLE_TASK]},
    )

    name: str = Field("", max_length=200, description="A name for the task.")
    robot: RobotSpec
    points: list[TaskPointIn] = Field(
        min_length=1, description="The points to visit (at most CYCLETIME_MAX_POINTS)."
    )
    start: StartIn | None = Field(None, description="Start pose (default: the first point).")
    return_to_start: bool = Field(False, description="Closed tour (true) or open path.")
    dwell_s: float = Field(
        0.0,
        ge=0.0,
        le=3600.0,
        description="Process time per point, s (points[k].dwell_s overrides it).",
    )
    groups: list[GroupIn] | None = Field(
        None, max_length=10_000, description="Groups of points (order constraints)."
    )
    group_order: list[Annotated[list[Name], Field(min_length=2, max_length=2)]] | None = Field(
        None,
        max_length=10_000,
        description="Pairs [g, h] of group ids: every point of group g is visited before every "
        "point of group h.",
    )
    options: OptionsIn | None = Field(None, description="Planner options.")
    cell: list[dict[str, Any]] | None = Field(
        None,
        max_length=256,
        description="The static solids around the robot, in its base frame (URDF conventions): "
        "each {name, type: box | sphere | cylinder | capsule | halfspace | mesh, its sizes, "
        "xyz, rpy}; a mesh needs 'mesh_id', a mesh stored with POST /v1/meshes. A task with a "
        "cell is checked for clearance "
        "(options.collision).",
    )

    @field_validator("cell", mode="after")
    @classmethod
    def _cell_meshes(cls, v: list[dict[str, Any]] | None) -> list[dict[str, Any]] | None:
        _no_mesh_file(v, "cell")
        return v


# --------------------------------------------------------------------------------------------
# The result document, generated from the planner's result dataclasses


def _model_type(hint: Any, models: dict[type, type[BaseModel]]) -> Any:
    """The pydantic type of a document field's type hint (see :mod:`planner.document`)."""
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if origin in (types.UnionType, typing.Union):
        parts = tuple(_model_type(a, models) for a in args)
        out = parts[0]
        for p in parts[1:]:
            out = out | p
        return out
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return list[_model_type(args[0], models)]  # type: ignore[misc]
        return list[Any]
    if origin is dict:
        return dict[str, _model_type(args[1], models)]  # type: ignore[misc]
    if hint is planner.PlanOptions:
        return OptionsIn
    if isinstance(hint, type) and dataclasses.is_dataclass(hint):
        return _document_model(hint, models)
    return hint


def _document_model(cls: type, models: dict[type, type[BaseModel]]) -> type[BaseModel]:
    """A response model with the fields, JSON keys and descriptions of a result dataclass."""
    if cls in models:
        return models[cls]
    docs = _attribute_docs(cls.__doc__)
    fields: dict[str, Any] = {}
    for f in planner.document_fields(cls):
        kind = _model_type(f.hint, models)
        description = docs.get(f.name) or docs.get(f.key)
        name = f"{f.key}_" if f.key in ("from",) else f.key
        default: Any = ... if f.required and not f.omit_none else None
        fields[name] = (kind, Field(default, alias=f.key, description=description))
    model: type[BaseModel] = create_model(
        f"{cls.__name__}Doc" if cls.__name__ == "PlanResult" else cls.__name__,
        __config__=ConfigDict(extra="forbid", populate_by_name=True),
        **fields,
    )
    model.__doc__ = (cls.__doc__ or cls.__name__).strip().splitlines()[0]
    models[cls] = model
    return model


if TYPE_CHECKING:
    PlanResultDoc = BaseModel
else:
    PlanResultDoc = _document_model(planner.PlanResult, {})
    """The planner's result document, every key typed (generated from
    :class:`planner.PlanResult`, so the documented shape is the written one)."""
