"""``/v1/robots``: the registry robots and their default candidate libraries."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter

from service.dependencies import RobotInPath
from service.middleware import ParsedBodyRoute
from service.schemas import Problem, RobotInfo
from sotseq.robots.candidates import load_candidates
from sotseq.robots.model import known_robots, load_robot

router = APIRouter(tags=["robots"], route_class=ParsedBodyRoute)


@router.get("/robots", response_model=list[RobotInfo])
def robots() -> list[dict[str, Any]]:
    listing = []
    for name in known_robots():
        robot = load_robot(name)
        listing.append(
            {
                "name": name,
                "nq": robot.nq,
                "nv": robot.nv,
                "joint_names": robot.joint_names,
                "contacts": list(robot.default_contacts),
            }
        )
    return listing


@router.get("/robots/{name}/candidates", responses={404: {"model": Problem}})
def candidates(robot: RobotInPath) -> dict[str, Any]:
    """The robot's default candidate library (tasks identification chooses from)."""
    return load_candidates(robot).to_json()
