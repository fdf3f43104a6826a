"""The simulator's agents: a walking person with a looking-around head, and a robot that trails them.

The person follows a queue of *legs*: walk an optimal grid path (string-pulled
to straight segments) at a speed drawn from ``speed_mps``, or dwell in front of
a piece of furniture, turning the head to scan its surfaces.  A dwell may carry
an action (pick up / put down an object) executed at its middle.

The robot follower keeps a trail of the person's positions and drives towards
the newest trail point it can see in a straight line (so it goes round
corners like the person did), stopping once within its follow distance; its
pan camera turns towards the person at a limited rate.  At doorways and
corners it therefore loses sight of the person for a while.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..world.occupancy import OccupancyGrid
from ..world.planning import shortest_path
from .person import PersonPose

__all__ = ["Walk", "Dwell", "WalkingAgent", "RobotPose", "RobotFollower", "string_pull", "plan_walk"]


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def _turn(current: float, target: float, max_step: float) -> float:
    d = _wrap(target - current)
    return _wrap(current + max(-max_step, min(max_step, d)))


def string_pull(grid: OccupancyGrid, points: np.ndarray) -> np.ndarray:
    """Shorten a grid path (N, 2) to the waypoints where a straight line of sight breaks."""
    pts = np.asarray(points, dtype=float)
    if len(pts) <= 2:
        return pts
    out = [pts[0]]
    i = 0
    n = len(pts)
    while i < n - 1:
        cand = np.arange(i + 1, n)
        blocked = grid.segments_blocked(np.repeat(pts[i][None], len(cand), axis=0), pts[cand])
        j = max(i + 1, int(cand[np.argmax(blocked)]) - 1) if blocked.any() else n - 1
        out.append(pts[j])
        i = j
    return np.array(out)


def plan_walk(grid: OccupancyGrid, start: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """A straight-segment walking route (M, 2) from ``start`` to ``goal`` on the inflated ``grid``."""
    path = shortest_path(grid, np.asarray(start)[:2], np.asarray(goal)[:2])
    return string_pull(grid, path.points)


@dataclass
class Walk:
    """Walk along ``points`` (M, 2) at ``speed_mps``."""

    points: np.ndarray
    speed_mps: float
    travelled_m: float = 0.0

    def __post_init__(self) -> None:
        seg = np.linalg.norm(np.diff(self.points, axis=0), axis=1)
        self._cum = np.r_[0.0, np.cumsum(seg)]

    @property
    def length(self) -> float:
        return float(self._cum[-1])

    def at(self, s: float) -> tuple[np.ndarray, float]:
        """Position (2,) and heading (rad) at arc length ``s``."""
        s = min(max(s, 0.0), self.length)
        k = int(np.clip(np.searchsorted(self._cum, s, side="right") - 1, 0, len(self.points) - 2))
        a, b = self.points[k], self.points[k + 1]
        L = self._cum[k + 1] - self._cum[k]
        f = 0.0 if L <= 0 else (s - self._cum[k]) / L
        return a + f * (b - a), math.atan2(b[1] - a[1], b[0] - a[0])


@dataclass
class Dwell:
    """Stand for ``duration_s`` facing ``look_at`` (x, y, z), scanning with the head; ``action`` runs at the middle."""

    duration_s: float
    look_at: np.ndarray
    action: Callable[[float], None] | None = None
    elapsed_s: float = 0.0
    done_action: bool = False
    label: str = ""


@dataclass
class WalkingAgent:
    """An agent executing a queue of :class:`Walk` / :class:`Dwell` legs.

    ``next_legs`` is called whenever the queue runs empty and must return new legs
    (it gets the agent, so it can plan from the current position).  ``obstacle``,
    when given, returns another agent's (x, y): the walker waits (up to
    ``max_wait_s``) while it stands within ``keep_clear_m`` ahead.
    """

    position: np.ndarray
    yaw: float
    next_legs: Callable[[WalkingAgent], list]
    eye_height_m: float = 1.62
    turn_rate_rps: float = 3.5
    stride_m: float = 1.3
    legs: deque = field(default_factory=deque)
    head_yaw: float = 0.0
    head_pitch: float = -0.3
    gait_phase: float = 0.0
    gait_amplitude: float = 0.0
    speed_mps: float = 0.0
    scan_phase: float = 0.0
    t: float = 0.0
    obstacle: Callable[[], np.ndarray] | None = None
    keep_clear_m: float = 0.8
    max_wait_s: float = 3.0
    waited_s: float = 0.0

    def step(self, dt: float) -> None:
        """Advance by ``dt`` seconds (running dwell actions that fall due)."""
        remaining = dt
        moved = 0.0
        target_yaw = self.yaw
        walking = False
        guard = 0
        while remaining > 1e-9 and guard < 20:
            guard += 1
            if not self.legs:
                self.legs.extend(self.next_legs(self))
                if not self.legs:
                    break
            leg = self.legs[0]
            if isinstance(leg, Walk) and self._blocked(leg):
                self.waited_s += remaining
                break
            if isinstance(leg, Walk):
                self.waited_s = 0.0
                left_m = leg.length - leg.travelled_m
                step_m = min(left_m, leg.speed_mps * remaining)
                leg.travelled_m += step_m
                pos, heading = leg.at(leg.travelled_m)
                self.position = pos
                target_yaw = heading
                walking = True
                moved += step_m
                self.speed_mps = leg.speed_mps
                remaining -= step_m / leg.speed_mps if leg.speed_mps > 0 else remaining
                if leg.length - leg.travelled_m <= 1e-9:
                    self.legs.popleft()
            else:
                use = min(remaining, leg.duration_s - leg.elapsed_s)
                leg.elapsed_s += use
                remaining -= use
                d = leg.look_at[:2] - self.position
                if np.hypot(*d) > 1e-6:
                    target_yaw = math.atan2(d[1], d[0])
                if leg.action is not None and not leg.done_action and leg.elapsed_s >= leg.duration_s / 2:
                    leg.done_action = True
                    leg.action(self.t + dt - remaining)
                if leg.elapsed_s >= leg.duration_s - 1e-9:
                    self.legs.popleft()
                break
        self.t += dt
        self.yaw = _turn(self.yaw, target_yaw, self.turn_rate_rps * dt)
        # gait and head
        self.gait_phase = (self.gait_phase + 2 * math.pi * moved / self.stride_m) % (2 * math.pi)
        target_amp = 0.38 * min(1.0, self.speed_mps / 1.1) if walking else 0.0
        self.gait_amplitude += (target_amp - self.gait_amplitude) * min(1.0, 8.0 * dt)
        dwelling = bool(self.legs) and isinstance(self.legs[0], Dwell)
        self.scan_phase += dt * (2 * math.pi / (3.2 if dwelling else 4.5))
        if dwelling:
            leg = self.legs[0]
            dist = max(0.3, float(np.hypot(*(leg.look_at[:2] - self.position))))
            pitch = math.atan2(leg.look_at[2] - self.eye_height_m, dist)
            head_yaw = 0.6 * math.sin(self.scan_phase)
            head_pitch = max(-0.9, min(0.2, pitch))
        else:
            head_yaw = 0.4 * math.sin(self.scan_phase)
            head_pitch = -0.3
        self.head_yaw += (head_yaw - self.head_yaw) * min(1.0, 6.0 * dt)
        self.head_pitch += (head_pitch - self.head_pitch) * min(1.0, 6.0 * dt)

    def _blocked(self, leg: Walk) -> bool:
        """Wait while another agent stands within ``keep_clear_m`` ahead (at most ``max_wait_s``)."""
        if self.obstacle is None or self.waited_s >= self.max_wait_s:
            return False
        other = np.asarray(self.obstacle(), dtype=float)
        d = other - self.position
        dist = float(np.hypot(*d))
        if dist > self.keep_clear_m or dist < 1e-6:
            return False
        ahead, heading = leg.at(leg.travelled_m + 0.3)
        direction = ahead - self.position
        if np.hypot(*direction) < 1e-6:
            return False
        cosang = float(direction @ d) / (np.hypot(*direction) * dist)
        return cosang > 0.5

    def pose(self) -> PersonPose:
        """The current body pose."""
        return PersonPose(float(self.position[0]), float(self.position[1]), float(self.yaw), float(self.head_yaw),
                          float(self.head_pitch), float(self.gait_phase), float(self.gait_amplitude))

    @property
    def gaze_yaw(self) -> float:
        """World yaw of the head."""
        return _wrap(self.yaw + self.head_yaw)


@dataclass(frozen=True)
class RobotPose:
    """The robot's base and pan-tilt camera.

    Attributes
    ----------
    x, y : float
        Base position, metres.
    yaw : float
        Base heading, radians.
    camera_yaw : float
        World yaw of the camera's optical axis, radians.
    camera_pitch : float
        Radians, positive up.
    camera_height_m : float
    """

    x: float
    y: float
    yaw: float
    camera_yaw: float
    camera_pitch: float
    camera_height_m: float

    @property
    def camera_position(self) -> np.ndarray:
        return np.array([self.x, self.y, self.camera_height_m])


@dataclass
class RobotFollower:
    """Trails the person along their own path, keeping ``follow_distance_m``; pans the camera towards them.

    Parameters
    ----------
    grid : OccupancyGrid
        The grid inflated by the robot's radius (line-of-sight checks between trail points, re-planning).
    position : ndarray, shape (2,)
    follow_distance_m : float
        The robot stops once this close (metres).
    min_distance_m : float
        Closer than this the robot backs away (personal space).
    max_speed_mps : float
    pan_rate_rps : float
        Maximum camera pan rate, rad/s.
    camera_height_m : float
    """

    grid: OccupancyGrid
    position: np.ndarray
    follow_distance_m: float = 1.8
    min_distance_m: float = 1.0
    max_speed_mps: float = 1.4
    pan_rate_rps: float = 1.5
    turn_rate_rps: float = 2.5
    camera_height_m: float = 1.1
    yaw: float = 0.0
    camera_yaw: float = 0.0
    camera_pitch: float = 0.0
    trail: deque = field(default_factory=lambda: deque(maxlen=400))
    replans: int = 0

    def step(self, dt: float, person_xy: np.ndarray, look_at: np.ndarray) -> None:
        """Advance by ``dt`` given the person's floor position and the point the camera should aim at (3,)."""
        person_xy = np.asarray(person_xy, dtype=float)
        if not self.trail or np.hypot(*(person_xy - self.trail[-1])) > 0.1:
            self.trail.append(person_xy.copy())
        d = float(np.hypot(*(person_xy - self.position)))
        if d > self.follow_distance_m and self.trail:
            pts = np.array(self.trail)
            blocked = self.grid.segments_blocked(np.repeat(self.position[None], len(pts), axis=0), pts)
            free = np.flatnonzero(~blocked)
            if len(free):
                k = int(free.max())
                for _ in range(k):  # the robot short-cuts the trail up to the target
                    self.trail.popleft()
            else:
                # lost the trail (cornered): re-plan to the person and follow that path instead
                path = shortest_path(self.grid, self.position, person_xy)
                self.trail.clear()
                self.trail.extend(path.points[1:] if len(path.points) > 1 else path.points)
                self.replans += 1
            target = self.trail[0] if not len(free) else pts[k]
            vec = target - self.position
            dist = float(np.hypot(*vec))
            speed = min(self.max_speed_mps, 1.2 * (d - self.follow_distance_m) + 0.3)
            step = min(dist, speed * dt)
            if dist > 1e-6:
                self.position = self.position + vec / dist * step
                self.yaw = _turn(self.yaw, math.atan2(vec[1], vec[0]), self.turn_rate_rps * dt)
        elif d < self.min_distance_m and d > 1e-6:
            # personal space: back away from an approaching person (or step aside where backing is blocked)
            away = (self.position - person_xy) / d
            side = np.array([-away[1], away[0]])
            for direction in (away, 0.7 * away + 0.7 * side, 0.7 * away - 0.7 * side, side, -side):
                cand = self.position + direction * self.max_speed_mps * dt
                if not self.grid.is_blocked(cand)[()]:
                    self.position = cand
                    break
        aim = np.asarray(look_at, dtype=float) - np.array([*self.position, self.camera_height_m])
        target_yaw = math.atan2(aim[1], aim[0])
        target_pitch = math.atan2(aim[2], max(0.3, float(np.hypot(aim[0], aim[1]))))
        self.camera_yaw = _turn(self.camera_yaw, target_yaw, self.pan_rate_rps * dt)
        self.camera_pitch += (max(-0.35, min(0.35, target_pitch)) - self.camera_pitch) * min(1.0, 4.0 * dt)

    def pose(self) -> RobotPose:
        return RobotPose(float(self.position[0]), float(self.position[1]), float(self.yaw), float(self.camera_yaw),
                         float(self.camera_pitch), float(self.camera_height_m))
