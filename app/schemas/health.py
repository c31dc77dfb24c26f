"""Response models of the health routes."""

from __future__ import annotations

from pydantic import BaseModel, Field

__all__ = ["Health", "Readiness"]


class Health(BaseModel):
    """The process answers, and which version it runs."""

    status: str
    version: str = Field(description="The cycletime version (the OpenAPI info.version too).")


class Readiness(BaseModel):
    """Whether the service can take and run jobs, and each check's verdict."""

    status: str
    checks: dict[str, str]
    queued: int = 0
    running: int = 0
