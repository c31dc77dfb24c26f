"""The ``/v1`` API router: robots, meshes and jobs, behind the optional API key."""

from __future__ import annotations

from fastapi import APIRouter, Depends

from app.api.deps import require_api_key
from app.api.errors import ERROR_RESPONSES
from app.api.routes import jobs, meshes, program, robots, view

__all__ = ["api_router"]

api_router = APIRouter(dependencies=[Depends(require_api_key)], responses=ERROR_RESPONSES)
api_router.include_router(robots.router)
api_router.include_router(meshes.router)
api_router.include_router(jobs.router)
api_router.include_router(program.router)
api_router.include_router(view.router)
