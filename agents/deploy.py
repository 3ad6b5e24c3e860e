"""Closed-loop deployment with a safety driver: interventions and path RMSE along a route.

The paper's protocol: the policy drives the route from its start; when the
car is farther than ``intervention_lateral`` from the route's centre line, or its heading error exceeds
``max_heading``, or the env ends the episode early (off the road, into a house or, with traffic, into another car:
``collisions`` counts those), the safety driver
puts it back on the nearest centre-line point, heading along the route, and counts one
intervention. Path RMSE, over every step of the run: ``position_rmse_m``, the distance to the centre
line, and ``course_rmse_deg`` (Table II's yaw), the angle between the car's direction of travel (its
course: the direction from one pose of the driven path to the next, :func:`course_errors`) and the line's
tangent at the step's midpoint; the safety driver's resets are not steps. ``body_yaw_rmse_deg`` is the angle
between the car's body and the tangent. The two differ because the bicycle model's reference point is
mid-wheelbase, where the direction of travel is the body's yaw plus the slip angle ``atan(tan(steering) / 2)``
(up to 20 deg in a tight corner): a car exactly on the line travels along its tangent with its body off it in
every curve. (Table I's ``yaw_rmse_deg``, in :mod:`nerfgym.agents.poses`, is a third quantity: an
estimated body yaw against the true one.)
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import gymnasium as gym
import numpy as np

from nerfgym.agents.expert import ExpertConfig, rollout
from nerfgym.errors import ConfigError
from nerfgym.scale import at_scale, follows_scale
from nerfgym.town.routes import Route, wrap_angle


@dataclass(frozen=True)
class SafetyDriver:
    """When the safety driver steps in. Lengths in metres, angles in radians; a length left None follows the scene's
    scale (:func:`deploy` sets it)."""

    intervention_lateral: float = follows_scale(0.2)
    """Farther than this from the centre line [m; 0.2 at scale 1] (about the car leaving its lane) is an
    intervention."""
    max_heading: float = 0.8
    """A heading error beyond this (about 45 deg) is an intervention."""
    max_steps: int = 3000
    """The run stops here even if the route is not finished."""

    def __post_init__(self) -> None:
        if not ((self.intervention_lateral is None or self.intervention_lateral > 0) and self.max_heading > 0
                and self.max_steps > 0):
            raise ConfigError(f"SafetyDriver: positive limits expected, got {self}")


def deploy(policy, route: str, renderer: str = "reference", safety: SafetyDriver = SafetyDriver(),
           seed: int = 0, expert: ExpertConfig = ExpertConfig(), **options) -> dict:
    """Drive ``policy`` (anything with SB3's ``predict``; None: the pure-pursuit expert ``expert``) along
    ``route``.

    ``renderer``: "reference" (the reference town, the default) or "surface"; ``options`` go to the env.
    Returns interventions (``collisions``: those with another car), path RMSE (``position_rmse_m`` [m],
    ``course_rmse_deg`` and ``body_yaw_rmse_deg`` [deg]), steps, whether the route was finished, and the driven
    path (T, 3) [x, y, yaw].
    """
    # unwrapped: no time limit, the safety driver's max_steps is ours
    env = gym.make("NerfCity-v0", route=route, renderer=renderer, **options).unwrapped
    safety = at_scale(safety, env.scene.scale)  # type: ignore[attr-defined]

    def drive(obs, label: np.ndarray, start: bool) -> np.ndarray:
        return policy.predict(obs, episode_start=np.array([start]), deterministic=True)[0]

    def strayed(info: dict) -> bool:
        return (abs(info["lateral_error"]) > safety.intervention_lateral
                or abs(info["heading_error"]) > safety.max_heading)

    infos: list[dict] = []  # after each step
    start: list[np.ndarray] = []  # the pose the drive starts from
    resets: list[int] = []  # the path's steps that hold a reset (the car put back, then one step driven)
    interventions, finished, reset = 0, False, {"seed": seed, "options": {"start": 0.0}}
    while len(infos) < safety.max_steps:
        r = rollout(env, None if policy is None else drive, **reset, max_steps=safety.max_steps - len(infos),
                    until=strayed, expert=expert)
        start = start or [r.infos[0]["pose"]]
        infos += r.infos[1:]
        finished = bool(infos and infos[-1]["is_success"])
        if finished or not (r.terminated or r.stopped):
            break
        interventions += 1  # back on the centre line where the car is
        resets.append(len(infos))
        reset = {"seed": None, "options": {"start": float(infos[-1]["distance"])}}

    def rms_deg(angles: list[float]) -> float:
        return float(np.degrees(np.sqrt(np.mean(np.square(angles)))))

    lateral = [i["lateral_error"] for i in infos]
    path = np.stack(start + [i["pose"] for i in infos])
    course = course_errors(path, env.route, np.array(resets, np.int64))[0]  # type: ignore[attr-defined]
    return {"route": route, "renderer": renderer, "interventions": interventions,
            "collisions": sum(bool(i.get("crashed", False)) for i in infos),
            "position_rmse_m": float(np.sqrt(np.mean(np.square(lateral)))),
            "course_rmse_deg": rms_deg(list(course)),
            "body_yaw_rmse_deg": rms_deg([i["heading_error"] for i in infos]),
            "steps": len(infos), "finished": finished, "safety_driver": asdict(safety), "path": path}


# at scale 1 (times the route's): a racecar's driven step is about speed * dt = 0.05 m and turns < 0.1 rad
RESET_STEP, RESET_TURN = 0.12, 0.3  # [m], [rad]


def course_errors(path: np.ndarray, route: Route, resets: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The course error [rad] of each driven step of a path (T, 3) [x, y, yaw] along ``route``: the direction from
    one pose to the next (the bicycle model's ``yaw + slip``, exactly) against the route's tangent at the step's
    midpoint; and the lateral offset [m] there. The safety driver's resets (back on the line, heading along it) are
    left out: the steps ``resets`` (K,) where given (:func:`deploy` knows them), else those longer than
    ``RESET_STEP`` (times the route's scale; a racecar's speeds) or turning more than ``RESET_TURN``."""
    step = np.diff(path[:, :2], axis=0)
    if resets is not None:
        drive = np.ones(len(step), bool)
        drive[resets[resets < len(step)]] = False
    else:
        drive = ((np.linalg.norm(step, axis=1) < RESET_STEP * route.scale)
                 & (np.abs(wrap_angle(np.diff(path[:, 2]))) < RESET_TURN))
    idx, lateral = route.project(0.5 * (path[1:, :2] + path[:-1, :2]))
    return wrap_angle(np.arctan2(step[:, 1], step[:, 0]) - route.heading[idx])[drive], lateral[drive]


# [m] at scale 1 (times the route's): the in-lane band around the centre line, half the safety driver's
IN_LANE = 0.1


def yaw_breakdown(path: np.ndarray, route: Route, lane: float | None = None) -> dict[str, float]:
    """Course RMSE [deg] of one driven path (T, 3) [x, y, yaw] along ``route`` (:func:`course_errors`): over all
    steps (``course_rmse_deg``), over those within ``lane`` [m] of the centre line (default ``IN_LANE`` times the
    route's scale), and the out-of-lane steps' share of the steps and of the squared error."""
    lane = IN_LANE * route.scale if lane is None else lane
    err, lateral = course_errors(path, route)
    err2 = np.degrees(err) ** 2
    inside = np.abs(lateral) <= lane
    return {"all": float(np.sqrt(err2.mean())), "in lane": float(np.sqrt(err2[inside].mean())),
            "out": float(1 - inside.mean()), "out share": float(err2[~inside].sum() / err2.sum())}
