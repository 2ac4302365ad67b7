"""Which points of an aligned model the camera sees (the paper's step 3: "model points not
visible to the camera because scanning is one-directional are removed"); no Drake.

``remove_hidden_points`` is Katz et al.'s hidden-point removal (Open3D); ``visible_mask``
picks the method by the model: a mesh's own ray casting, HPR, or a cloud model's z-buffer.
"""

import numpy as np

from uuv_drake.perception.clouds import model_diameter, open3d_cloud

__all__ = ["HPR_RADIUS_FACTOR", "remove_hidden_points", "visible_mask"]

HPR_RADIUS_FACTOR = 100.0
"""Hidden-point-removal spherical-flip radius as a multiple of the camera–object distance
(Open3D's recommended scale; ``RegistrationParams.hpr_radius_factor``'s default)."""


def remove_hidden_points(
    model_points_in_scene: np.ndarray,
    camera_position: np.ndarray,
    *,
    normals: np.ndarray | None = None,
    radius_factor: float = HPR_RADIUS_FACTOR,
) -> np.ndarray:
    """Boolean mask of the points visible from the camera (Katz et al. hidden-point removal).

    Open3D's ``hidden_point_removal`` with spherical-flip radius = radius_factor × the largest
    camera–point distance (Open3D's recommended scale).  The paper's step 3: "model points not
    visible to the camera because scanning is one-directional are removed".  HPR is
    approximate at the silhouette (it keeps a few points a few degrees past the horizon);
    with outward ``normals`` the points facing away from the camera are dropped as well.
    """
    P = np.asarray(model_points_in_scene, dtype=np.float64).reshape(-1, 3)
    camera = np.asarray(camera_position, dtype=np.float64).reshape(3)
    if len(P) < 4:
        # No hull to flip onto: every point counts as visible (the normals still cull).
        mask = np.ones(len(P), bool)
    else:
        radius = radius_factor * float(np.max(np.linalg.norm(P - camera, axis=1)))
        _, visible = open3d_cloud(P).hidden_point_removal(camera, radius)
        mask = np.zeros(len(P), bool)
        mask[np.asarray(visible, dtype=int)] = True
    if normals is not None:
        mask &= np.einsum("ij,ij->i", np.asarray(normals, dtype=float), camera - P) > 0.0
    return mask


def visible_mask(D, N, camera, normals_oriented, params, surface=None, X_SM=None) -> np.ndarray:
    """Mask of the aligned model points D (normals N) that the camera sees.

    Oriented normals (a mesh): back faces are culled first (cheap and exact), then the
    self-occluded fronts are removed: with the mesh (``surface``, model frame, and the pose
    X_SM) exactly, by a ray from the camera to each point that must meet the mesh no nearer
    than the point; without it by HPR.  Unsigned normals (a cloud): a z-buffer.
    """
    if not normals_oriented:
        from uuv_drake.perception.clouds import camera_pixels, zbuffer_front

        pixels = camera_pixels(D, camera, points_per_pixel=params.zbuffer_points_per_pixel)
        visible = np.zeros(len(D), bool)
        visible[np.flatnonzero(pixels.front)[zbuffer_front(pixels, params.zbuffer_depth_pixels)]] = True
        return visible
    facing = np.einsum("ij,ij->i", N, camera - D) > 0.0
    visible = np.zeros(len(D), bool)
    if surface is not None:
        # In the model frame, where the mesh's ray-casting scene is (a rigid motion keeps t).
        R, p = X_SM[:3, :3], X_SM[:3, 3]
        S_M = (camera - p) @ R
        toward = (np.compress(facing, D, axis=0) - p) @ R - S_M
        distance = np.linalg.norm(toward, axis=1)
        t, _ = surface.cast(np.broadcast_to(S_M, toward.shape), toward)
        tolerance = params.visibility_tolerance_fraction * model_diameter(surface.vertices)
        visible[np.flatnonzero(facing)[t >= distance - tolerance]] = True
        return visible
    visible[np.flatnonzero(facing)[
        remove_hidden_points(D[facing], camera, radius_factor=params.hpr_radius_factor)
    ]] = True  # fmt: skip
    return visible
