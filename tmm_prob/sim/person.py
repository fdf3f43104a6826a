"""The person's articulated body: exact COCO-17 keypoints and a box mesh built on them.

The body is posed from its floor position, body yaw, head yaw and pitch
(relative to the body) and a gait phase; legs and arms swing in the sagittal
plane while walking.  Body segments (head, torso, upper and lower arms,
thighs, shins) are boxes spanning the keypoints, so the rendered body and the
keypoints agree exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .mesh import Mesh, box_mesh, concatenate_meshes, segment_boxes_mesh

__all__ = ["COCO_KEYPOINTS", "PersonPose", "PersonBody", "person_keypoints", "person_mesh", "eye_point"]

#: COCO-17 keypoint names in order.
COCO_KEYPOINTS = (
    "nose", "left_eye", "right_eye", "left_ear", "right_ear",
    "left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist",
    "left_hip", "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle",
)


@dataclass(frozen=True)
class PersonBody:
    """Body dimensions (metres) and appearance.

    Attributes
    ----------
    height_m : float
        Standing height; every other length scales with it.
    shirt_rgb, trousers_rgb, skin_rgb : tuple of int
    """

    height_m: float = 1.72
    shirt_rgb: tuple[int, int, int] = (200, 60, 60)
    trousers_rgb: tuple[int, int, int] = (50, 60, 110)
    skin_rgb: tuple[int, int, int] = (230, 190, 160)


@dataclass(frozen=True)
class PersonPose:
    """Where the person is and how they stand.

    Attributes
    ----------
    x, y : float
        Floor position, metres.
    yaw : float
        Body heading, radians.
    head_yaw : float
        Head yaw relative to the body, radians.
    head_pitch : float
        Head pitch, radians (negative looks down).
    gait_phase : float
        Radians; legs swing with ``sin(gait_phase)``.
    gait_amplitude : float
        Leg swing amplitude, radians (0 standing).
    """

    x: float
    y: float
    yaw: float
    head_yaw: float = 0.0
    head_pitch: float = 0.0
    gait_phase: float = 0.0
    gait_amplitude: float = 0.0


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _ry(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _head_rotation(pose: PersonPose) -> np.ndarray:
    # pitch about the head's y (left) axis; negative pitch = looking down (x forward tips down)
    return _rz(pose.yaw + pose.head_yaw) @ _ry(-pose.head_pitch)


def _head_center(pose: PersonPose, body: PersonBody) -> np.ndarray:
    s = body.height_m / 1.72
    return np.array([pose.x, pose.y, 1.60 * s])


def eye_point(pose: PersonPose, body: PersonBody = PersonBody()) -> np.ndarray:
    """World (3,) mid-eye point: where the person's camera is."""
    s = body.height_m / 1.72
    return _head_center(pose, body) + _head_rotation(pose) @ (np.array([0.095, 0.0, 0.02]) * s)


def person_keypoints(pose: PersonPose, body: PersonBody = PersonBody()) -> np.ndarray:
    """World COCO-17 keypoints, shape (17, 3), metres."""
    s = body.height_m / 1.72
    Rb = _rz(pose.yaw)
    base = np.array([pose.x, pose.y, 0.0])

    def world(p_body: np.ndarray) -> np.ndarray:
        return base + Rb @ p_body

    swing = pose.gait_amplitude * math.sin(pose.gait_phase)
    hip_z, thigh, shin = 0.92 * s, 0.44 * s, 0.42 * s
    sh_z, upper, fore = 1.42 * s, 0.29 * s, 0.26 * s
    pts = {}
    for side, sign, phase in (("left", 1.0, 1.0), ("right", -1.0, -1.0)):
        a = phase * swing  # leg angle, forward positive
        knee_bend = max(0.0, -phase * pose.gait_amplitude * math.cos(pose.gait_phase)) * 0.8
        hip = np.array([0.0, sign * 0.10 * s, hip_z])
        knee = hip + thigh * np.array([math.sin(a), 0.0, -math.cos(a)])
        b = a - knee_bend
        ankle = knee + shin * np.array([math.sin(b), 0.0, -math.cos(b)])
        arm = -a * 0.8  # arms swing against the legs
        shoulder = np.array([0.0, sign * 0.19 * s, sh_z])
        elbow = shoulder + upper * np.array([math.sin(arm), 0.0, -math.cos(arm)])
        fa = arm + 0.25
        wrist = elbow + fore * np.array([math.sin(fa), 0.0, -math.cos(fa)])
        pts[f"{side}_hip"], pts[f"{side}_knee"], pts[f"{side}_ankle"] = hip, knee, ankle
        pts[f"{side}_shoulder"], pts[f"{side}_elbow"], pts[f"{side}_wrist"] = shoulder, elbow, wrist
    out = np.zeros((17, 3))
    for k, name in enumerate(COCO_KEYPOINTS[5:], start=5):
        out[k] = world(pts[name])
    hc = _head_center(pose, body)
    Rh = _head_rotation(pose)
    head_local = {
        "nose": (0.105, 0.0, -0.01), "left_eye": (0.09, 0.033, 0.02), "right_eye": (0.09, -0.033, 0.02),
        "left_ear": (0.0, 0.08, 0.0), "right_ear": (0.0, -0.08, 0.0),
    }
    for k, name in enumerate(COCO_KEYPOINTS[:5]):
        out[k] = hc + Rh @ (np.asarray(head_local[name]) * s)
    return out


def person_mesh(pose: PersonPose, instance: int, body: PersonBody = PersonBody(),
                keypoints: np.ndarray | None = None) -> Mesh:
    """Boxes of the body (head, neck+torso, upper/lower arms, thighs, shins) with one instance id."""
    kp = person_keypoints(pose, body) if keypoints is None else keypoints
    s = body.height_m / 1.72
    K = {n: kp[i] for i, n in enumerate(COCO_KEYPOINTS)}
    side = np.array([-math.sin(pose.yaw), math.cos(pose.yaw), 0.0])
    hc = _head_center(pose, body)
    mid_sh = 0.5 * (K["left_shoulder"] + K["right_shoulder"])
    mid_hip = 0.5 * (K["left_hip"] + K["right_hip"])
    up = np.array([0.0, 0.0, 1.0])
    shirt, skin, trousers = (np.asarray(c, dtype=float) for c in (body.shirt_rgb, body.skin_rgb, body.trousers_rgb))
    p0, p1, wd, colours = [], [], [], []

    def seg(a: np.ndarray, b: np.ndarray, width: float, depth: float, rgb: np.ndarray) -> None:
        p0.append(a)
        p1.append(b)
        wd.append((width * s, depth * s))
        colours.append(rgb)

    seg(mid_hip - 0.04 * s * up, mid_sh + 0.04 * s * up, 0.40, 0.22, shirt)  # torso
    seg(mid_sh, hc - 0.1 * s * up, 0.10, 0.10, skin)  # neck
    for lr in ("left", "right"):
        seg(K[f"{lr}_shoulder"], K[f"{lr}_elbow"], 0.09, 0.09, shirt)
        seg(K[f"{lr}_elbow"], K[f"{lr}_wrist"], 0.075, 0.075, skin)
        seg(K[f"{lr}_hip"], K[f"{lr}_knee"], 0.14, 0.14, trousers)
        seg(K[f"{lr}_knee"], K[f"{lr}_ankle"] - 0.06 * s * up, 0.11, 0.11, trousers)
    wd_a = np.array(wd)
    limbs = segment_boxes_mesh(np.array(p0), np.array(p1), wd_a[:, 0], wd_a[:, 1], side, instance, np.array(colours))
    # head: a box around the head centre, turned with the head
    head = box_mesh(hc, np.array([0.19, 0.16, 0.23]) * s, pose.yaw + pose.head_yaw, instance, body.skin_rgb)
    parts = [head, limbs]
    return concatenate_meshes(parts)
