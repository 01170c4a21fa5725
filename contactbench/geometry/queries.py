"""Closest-point and deepest-penetration queries of point clouds against SDFs.

These are the oracles' inner loop (thesis Alg. 4.2 MVO and Alg. 4.3 TAMVO):
for each object pose, the object point with the smallest signed distance to
the environment, with the contact normal there.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from contactbench.geometry import _kernels
from contactbench.geometry.sdf import SDFGrid, check_points
from contactbench.geometry.transforms import (
    check_poses,
    pose_compose,
    pose_disturbances,
    pose_inverse,
    quat_to_matrix,
)


@dataclass(frozen=True)
class ClosestPoints:
    """Result of a closest-point query over a batch of poses (batch shape ``B``).

    Attributes
    ----------
    distance : (*B,) float64
        Minimum signed distance over the cloud; negative means penetration.
    index : (*B,) int64
        Arg-min index into the query cloud (lowest index among ties).
    point : (*B, 3) float64
        The arg-min point, in the cloud's (object) frame.
    point_world : (*B, 3) float64
        The same point in the SDF's frame.
    normal : (*B, 3) float64
        Unit contact normal (normalised SDF gradient) in the SDF's frame,
        pointing out of the SDF's solid.
    """

    distance: np.ndarray
    index: np.ndarray
    point: np.ndarray
    point_world: np.ndarray
    normal: np.ndarray


TIE_M = 1e-6
"""Points within this of the minimum count as tied; the lowest cloud index wins."""


def closest_points(points: np.ndarray, sdf: SDFGrid, poses: np.ndarray, *,
                   tie: float = TIE_M) -> ClosestPoints:
    """Closest object point to the SDF's solid, for each object pose.

    Ties within ``tie`` metres resolve to the lowest cloud index, so a flat
    face resting on flat ground gives the same point at every pose instead of
    whichever one float rounding favours (the planners' oracles rely on it).

    Parameters
    ----------
    points : (N, 3) float64, object frame
    sdf : SDFGrid
        Environment SDF, in the frame the poses are expressed in.
    poses : (7,) or (T, 7) float64
        Object poses [x, y, z, qx, qy, qz, qw] in the SDF's frame.

    Returns
    -------
    ClosestPoints
        Batch shape () for one pose, (T,) for T poses.
    """
    pts = check_points(points)
    if len(pts) == 0:
        raise ValueError("points must hold at least one point; got an empty (0, 3) array")
    p = check_poses(poses)
    batch = p.shape[:-1]
    flat = p.reshape(-1, 7)
    rot = np.ascontiguousarray(quat_to_matrix(flat[:, 3:]))
    trans = np.ascontiguousarray(flat[:, :3])
    dist, idx, world, grad = _kernels.min_over_poses(sdf.packed, sdf.origin,
                                                     sdf.resolution, sdf.encloses_solid, pts,
                                                     rot, trans, float(tie))
    norm = np.linalg.norm(grad, axis=1, keepdims=True)
    normal = np.divide(grad, norm, out=np.zeros_like(grad), where=norm > 1e-12)
    return ClosestPoints(distance=dist.reshape(batch), index=idx.reshape(batch),
                         point=pts[idx].reshape(*batch, 3),
                         point_world=world.reshape(*batch, 3),
                         normal=normal.reshape(*batch, 3))


def closest_points_disturbed(points: np.ndarray, sdf: SDFGrid, poses: np.ndarray,
                             steps: float | list[float] | tuple[float, ...] = (1e-2,),
                             ) -> ClosestPoints:
    """Closest points at each pose and at its spatial disturbances (thesis Alg. 4.3).

    Each pose is perturbed by +/- n_s along each of x, y, z, roll, pitch and
    yaw, for every n_s in ``steps`` (STOCS default: ``[1e-2]``).

    Returns
    -------
    ClosestPoints
        Batch shape (T, 1 + 12 * len(steps)): column 0 is the undisturbed pose,
        then the 12 disturbances of each step in the order of
        :func:`~contactbench.geometry.transforms.pose_disturbances`.
    """
    p = check_poses(poses).reshape(-1, 7)
    step_list = [steps] if np.isscalar(steps) else list(steps)
    if not step_list or not all(np.isfinite(s) and s > 0 for s in step_list):
        raise ValueError(f"steps must be positive disturbance sizes (m and rad), e.g. [1e-2]; "
                         f"got {steps!r}")
    cols = [p[:, None, :]] + [pose_disturbances(p, float(s)) for s in step_list]
    batch = np.concatenate(cols, axis=1)
    return closest_points(points, sdf, batch)


def penetration(sdf_a: SDFGrid, pose_a: np.ndarray, points_b: np.ndarray,
                pose_b: np.ndarray) -> ClosestPoints:
    """Object-object contact: the SDF of A against the point cloud of B.

    Parameters
    ----------
    sdf_a : SDFGrid in A's frame
    pose_a, pose_b : (7,) or (T, 7) world poses of A and B (broadcast together)
    points_b : (N, 3) B's cloud in B's frame

    Returns
    -------
    ClosestPoints
        ``distance`` < 0 is the deepest penetration of B into A. ``point`` is in
        B's frame; ``point_world`` and ``normal`` are in the world frame, the
        normal pointing out of A.
    """
    pa = check_poses(pose_a, "pose_a")
    pb = check_poses(pose_b, "pose_b")
    rel = pose_compose(pose_inverse(pa), pb)
    res = closest_points(points_b, sdf_a, rel)
    pa_b = np.broadcast_to(pa, (*res.distance.shape, 7))
    rot_a = quat_to_matrix(pa_b[..., 3:])
    world = np.einsum("...ij,...j->...i", rot_a, res.point_world) + pa_b[..., :3]
    normal = np.einsum("...ij,...j->...i", rot_a, res.normal)
    return ClosestPoints(distance=res.distance, index=res.index, point=res.point,
                         point_world=world, normal=normal)
