"""``/v1/robots``: store URDF robots with their load options; list them with the built-in ones."""

from __future__ import annotations

import shutil
from typing import Annotated, Any

from fastapi import APIRouter, Body, Depends, HTTPException, Query, Response, status

from app.api.deps import BuiltinsDep, HelpersDep, SettingsDep, StoreDep, require_json_body
from app.api.errors import HELPER_RESPONSES, JSON_BODY_RESPONSES, helper_error, http_error
from app.jobs.models import RobotRecord
from app.schemas.errors import ErrorResponse
from app.schemas.planning import EXAMPLE_URDF, RobotIn
from app.schemas.robots import RobotList, RobotOut
from app.services import convert
from app.services.bundles import Bundle, decode_bundle, unpack_bundle
from app.services.convert import BUILTIN_PREFIX
from app.services.offload import inspect_bundle, inspect_robot
from app.services.robots import check_urdf_size

__all__ = ["router"]

router = APIRouter(prefix="/robots", tags=["robots"])

_NOT_FOUND: dict[int | str, dict[str, Any]] = {
    404: {"model": ErrorResponse, "description": "No robot with this id."}
}

ROBOT_EXAMPLES: dict[str, Any] = {
    "demo2": {
        "summary": "A two-joint arm",
        "value": {"name": "demo2", "urdf": EXAMPLE_URDF},
    },
    "demo2_limits": {
        "summary": "The same arm with a tool frame and reduced limits on j2",
        "value": {
            "name": "demo2 (slow wrist)",
            "urdf": EXAMPLE_URDF,
            "active_joints": ["j1", "j2"],
            "tool_frame": "tool0",
            "limits": {"j2": {"effort": 40.0, "velocity": [-2.0, 2.5]}},
        },
    },
}


def _stored(
    rec: RobotRecord, include_urdf: bool = False, bundle_extra: dict[str, Any] | None = None
) -> RobotOut:
    bundle = None if rec.bundle is None else {**rec.bundle, **(bundle_extra or {})}
    return convert.robot_out(
        rec.summary,
        robot_id=rec.id,
        name=rec.name,
        builtin=False,
        options=rec.options,
        urdf=rec.urdf,
        created_at=rec.created_at,
        include_urdf=include_urdf,
        bundle=bundle,
    )


def _builtin(name: str, out: dict[str, Any], include_urdf: bool = False) -> RobotOut:
    return convert.robot_out(
        out["ok"],
        robot_id=BUILTIN_PREFIX + name,
        name=name,
        builtin=True,
        options={},
        urdf=out["urdf"],
        created_at=None,
        include_urdf=include_urdf,
    )


def _no_robot(robot_id: str) -> HTTPException:
    return http_error(404, f"no robot with id {robot_id!r}", field="robot_id", value=robot_id)


@router.post(
    "",
    status_code=status.HTTP_201_CREATED,
    response_model=RobotOut,
    responses={
        413: {
            "model": ErrorResponse,
            "description": "The URDF, or the mesh bundle (its files, its size once extracted), "
            "is too large.",
        },
        **JSON_BODY_RESPONSES,
        **HELPER_RESPONSES,
    },
    dependencies=[Depends(require_json_body)],
)
def create_robot(
    body: Annotated[RobotIn, Body(openapi_examples=ROBOT_EXAMPLES)],
    response: Response,
    settings: SettingsDep,
    store: StoreDep,
    helpers: HelpersDep,
) -> RobotOut:
    """Store a robot: load its URDF with the options and answer its joints and limits.

    With ``mesh_bundle`` (a zip or tar.gz, base64, of the package folders its ``package://``
    paths name), its STL and OBJ files are checked and stored, and every ``<collision>`` mesh
    of the URDF must be among them and read: jobs on the robot then check its links' clearance
    with those meshes. Without one, a cell job on a robot whose URDF has collision meshes is
    refused, naming the first mesh it cannot find.
    """
    check_urdf_size(body.urdf, settings, "urdf")
    options = convert.robot_options(body)
    spec = {"urdf": body.urdf, **options}
    out = helpers.call(inspect_robot, spec)
    if "error" in out:
        raise helper_error(out)
    summary = out["ok"]
    bundle: Bundle | None = None
    checked: dict[str, Any] = {}
    if body.mesh_bundle is not None:
        bundle = unpack_bundle(decode_bundle(body.mesh_bundle), settings)
        try:
            found = helpers.call(
                inspect_bundle,
                spec,
                str(bundle.path),
                settings.max_mesh_bytes,
                settings.max_mesh_triangles,
            )
            if "error" in found:
                raise helper_error(found)
        except BaseException:
            if bundle.created and bundle.id not in store.robot_bundles():
                shutil.rmtree(bundle.path, ignore_errors=True)
            raise
        checked = {"skipped": list(bundle.skipped), **found["ok"]}
    rec = store.create_robot(
        name=body.name or summary["name"],
        urdf=body.urdf,
        options=options,
        summary=summary,
        bundle=None if bundle is None else bundle.describe(),
    )
    response.headers["Location"] = f"/v1/robots/{rec.id}"
    return _stored(rec, bundle_extra=checked)


@router.get("", response_model=RobotList, responses=HELPER_RESPONSES)
def list_robots(store: StoreDep, helpers: HelpersDep, builtins: BuiltinsDep) -> RobotList:
    """List the built-in robots, then the stored ones."""
    robots = [_builtin(n, builtins.get(n, helpers)) for n in builtins.names]
    robots += [_stored(r) for r in store.list_robots()]
    return RobotList(robots=robots)


@router.get("/{robot_id}", response_model=RobotOut, responses={**_NOT_FOUND, **HELPER_RESPONSES})
def get_robot(
    robot_id: str,
    store: StoreDep,
    helpers: HelpersDep,
    builtins: BuiltinsDep,
    include_urdf: Annotated[bool, Query(description="Include the URDF text.")] = False,
) -> RobotOut:
    """One robot, by id (``builtin:<name>`` for the built-in ones)."""
    if robot_id.startswith(BUILTIN_PREFIX):
        name = robot_id[len(BUILTIN_PREFIX) :]
        if name in builtins.names:
            return _builtin(name, builtins.get(name, helpers), include_urdf)
    else:
        rec = store.get_robot(robot_id)
        if rec is not None:
            return _stored(rec, include_urdf)
    raise _no_robot(robot_id)


@router.delete(
    "/{robot_id}",
    status_code=status.HTTP_204_NO_CONTENT,
    responses={
        **_NOT_FOUND,
        409: {"model": ErrorResponse, "description": "Built-in robots cannot be deleted."},
    },
)
def delete_robot(robot_id: str, store: StoreDep, settings: SettingsDep) -> Response:
    """Delete a stored robot (jobs that used it keep their own copy). Its mesh bundle's files
    go with it unless another robot or a queued or running job uses them."""
    if robot_id.startswith(BUILTIN_PREFIX):
        raise http_error(
            409,
            f"{robot_id!r} is a built-in robot and cannot be deleted",
            field="robot_id",
            value=robot_id,
        )
    rec = store.get_robot(robot_id)
    if rec is None or not store.delete_robot(robot_id):
        raise _no_robot(robot_id)
    if rec.bundle is not None:
        bid = str(rec.bundle["id"])
        if bid not in store.robot_bundles() and not store.jobs_using(bid):
            shutil.rmtree(settings.bundles_dir / bid, ignore_errors=True)
    return Response(status_code=status.HTTP_204_NO_CONTENT)
