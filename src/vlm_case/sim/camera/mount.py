"""Camera mount, pose and the pinhole projection shared by the renderer and its tests.

World frame: x east, y north, z up (the route's frame). Camera frame: x right, y up, looking
along -z (OpenGL's). Pixels: origin at the top-left corner, u to the right, v down.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vlm_case.sim.route import Route
from vlm_case.validation import InvalidInputError, positive, settings, within

FloatArray = NDArray[np.float64]


@settings
class CameraMount:
    """Where the front camera sits on the ego (CARLA-like hood camera).

    Attributes:
        height_m: above the road.
        forward_m: ahead of the vehicle's reference point.
        pitch_deg: tilt; negative looks down.
        fov_deg: horizontal field of view.
        near_m, far_m: clipping distances.
    """

    height_m: float = positive(1.6)
    forward_m: float = 1.0
    pitch_deg: float = within(-3.0, -45.0, 45.0)
    fov_deg: float = within(90.0, 10.0, 150.0)
    near_m: float = positive(0.3)
    far_m: float = 1500.0

    def __post_init__(self) -> None:
        if self.far_m <= self.near_m:
            raise InvalidInputError("far_m: must exceed near_m")


@dataclass(frozen=True, slots=True)
class CameraPose:
    """Camera position (m) and orientation (rad) in the world frame."""

    x_m: float
    y_m: float
    z_m: float
    yaw_rad: float
    pitch_rad: float
    roll_rad: float = 0.0

    @property
    def position(self) -> FloatArray:
        """[x, y, z]."""
        return np.array([self.x_m, self.y_m, self.z_m])

    def basis(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Unit vectors right, up and forward of the camera in the world frame."""
        cy, sy = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        cp, sp = math.cos(self.pitch_rad), math.sin(self.pitch_rad)
        forward = np.array([cy * cp, sy * cp, sp])
        right = np.array([sy, -cy, 0.0])
        up = np.cross(right, forward)
        if self.roll_rad:
            cr, sr = math.cos(self.roll_rad), math.sin(self.roll_rad)
            right, up = cr * right + sr * up, -sr * right + cr * up
        return right, up, forward


def camera_pose(
    route: Route,
    s_m: float,
    lateral_offset_m: float = 0.0,
    heading_error_rad: float = 0.0,
    mount: CameraMount | None = None,
    jitter: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> CameraPose:
    """The camera's pose for the ego at lane-frame pose (s, e_y, e_psi) on ``route``.

    ``jitter`` adds (yaw, pitch, roll) in radians: the per-frame camera shake of a dataset.
    """
    mount = mount if mount is not None else CameraMount()
    x, y = route.position_at(s_m)
    heading = float(route.heading_at(s_m))
    normal = (-math.sin(heading), math.cos(heading))
    yaw = heading + heading_error_rad
    cx = float(x) + lateral_offset_m * normal[0] + mount.forward_m * math.cos(yaw)
    cy = float(y) + lateral_offset_m * normal[1] + mount.forward_m * math.sin(yaw)
    return CameraPose(
        cx,
        cy,
        mount.height_m,
        yaw + jitter[0],
        math.radians(mount.pitch_deg) + jitter[1],
        jitter[2],
    )


def view_matrix(pose: CameraPose) -> FloatArray:
    """World to camera (OpenGL convention: looking along -z)."""
    right, up, forward = pose.basis()
    rotation = np.stack([right, up, -forward])
    matrix = np.eye(4)
    matrix[:3, :3] = rotation
    matrix[:3, 3] = -rotation @ pose.position
    return matrix


def projection_matrix(mount: CameraMount, aspect: float) -> FloatArray:
    """Camera to clip space for a horizontal field of view and width / height ``aspect``."""
    tan_x = math.tan(math.radians(mount.fov_deg) / 2.0)
    tan_y = tan_x / aspect
    near, far = mount.near_m, mount.far_m
    matrix = np.zeros((4, 4))
    matrix[0, 0] = 1.0 / tan_x
    matrix[1, 1] = 1.0 / tan_y
    matrix[2, 2] = -(far + near) / (far - near)
    matrix[2, 3] = -2.0 * far * near / (far - near)
    matrix[3, 2] = -1.0
    return matrix


def project_points(
    points_m: FloatArray, pose: CameraPose, mount: CameraMount, width_px: int, height_px: int
) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
    """Pixel coordinates (u, v) of world points, and whether each lies in front of the camera.

    Args:
        points_m: (n, 3) world points.
    """
    points = np.atleast_2d(np.asarray(points_m, dtype=np.float64))
    homogeneous = np.c_[points, np.ones(len(points))]
    clip = (projection_matrix(mount, width_px / height_px) @ view_matrix(pose) @ homogeneous.T).T
    w = clip[:, 3]
    in_front = w > mount.near_m
    safe = np.where(in_front, w, np.nan)
    u = (clip[:, 0] / safe + 1.0) * 0.5 * width_px
    v = (1.0 - clip[:, 1] / safe) * 0.5 * height_px
    return u, v, in_front
