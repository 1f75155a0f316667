"""Camera images: a z-buffered ray-cast/raster renderer of sky, ground and shaded boxes.

Each pixel's ray meets the ground (Newton on the height field) or the sky; each box face that
faces the camera is then rasterised over its projected bounding rectangle with an exact
ray-plane depth per pixel, so the depth order is right for any overlap. Colours are per class
with deterministic texture noise attached to the surface (it moves with the object).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

from dogm_pipeline.synthetic.ground import ray_ground_distance
from dogm_pipeline.synthetic.network import (
    LANE_OFFSET_M,
    MATERIAL_BUILDING,
    ROAD_HALF_WIDTH_M,
    SIDEWALK_OUTER_M,
)

#: Mask value of pixels that see the sky / the ground.
PIXEL_SKY = -2
PIXEL_GROUND = -1
MAX_GROUND_DISTANCE_M = 250.0
#: Near clipping distance of the box faces, metres.
NEAR_M = 0.05
#: The ground is intersected exactly every GROUND_STEP_PX pixels and interpolated between.
GROUND_STEP_PX = 4

#: RGB colours per nuScenes category and per static material.
CATEGORY_RGB: dict[str, tuple[int, int, int]] = {
    "vehicle.car": (190, 40, 40),
    "vehicle.truck": (235, 140, 30),
    "vehicle.bus.rigid": (235, 205, 40),
    "vehicle.trailer": (140, 100, 70),
    "vehicle.construction": (250, 220, 0),
    "vehicle.emergency.police": (30, 50, 170),
    "vehicle.motorcycle": (160, 40, 170),
    "vehicle.bicycle": (30, 170, 170),
    "human.pedestrian.adult": (240, 110, 170),
}
MATERIAL_RGB: dict[int, tuple[int, int, int]] = {
    0: (175, 165, 150),  # building
    1: (130, 120, 110),  # wall
    2: (85, 85, 90),  # pole
    3: (60, 120, 50),  # vegetation
    4: (120, 110, 60),  # clutter
}


@numba.njit(cache=True)
def _hash01(ix: int, iy: int, salt: int) -> float:
    h = (ix * 73856093) ^ (iy * 19349663) ^ (salt * 83492791)
    h = (h ^ (h >> 13)) * 1274126177
    h = h ^ (h >> 16)
    return (h & 0xFFFF) / 65535.0


@numba.njit(cache=True)
def _pixel_ray(
    r: np.ndarray, fx: float, fy: float, cx: float, cy: float, u: float, v: float
) -> tuple[float, float, float]:
    """Unit world direction of the ray through continuous pixel coordinates (u, v)."""
    xn = (u - cx) / fx
    yn = (v - cy) / fy
    dx = r[0, 0] * xn + r[0, 1] * yn + r[0, 2]
    dy = r[1, 0] * xn + r[1, 1] * yn + r[1, 2]
    dz = r[2, 0] * xn + r[2, 1] * yn + r[2, 2]
    n = math.sqrt(dx * dx + dy * dy + dz * dz)
    return dx / n, dy / n, dz / n


@numba.njit(cache=True)
def render_kernel(
    intrinsic: np.ndarray,
    world_from_cam: np.ndarray,
    boxes: np.ndarray,
    box_rgb: np.ndarray,
    box_material: np.ndarray,
    ground_params: np.ndarray,
    street_coords: np.ndarray,
    out_rgb: np.ndarray,
    out_instance: np.ndarray,
    out_depth: np.ndarray,
) -> None:
    """Render one image.

    Args:
        intrinsic: (3, 3) float64 pinhole intrinsic of this image size.
        world_from_cam: (4, 4) float64 camera pose (camera frame x right, y down, z forward).
        boxes: (K, 7) float64 (cx, cy, cz, yaw, length, width, height) world.
        box_rgb: (K, 3) float64 base colour 0..255.
        box_material: (K,) int64 material id (MATERIAL_BUILDING gets windows), -1 for objects.
        ground_params: (G, 4) float64 ground.
        street_coords: (S,) float64 street centre lines (x and y of the square grid).
        out_rgb: (H, W, 3) uint8 image (RGB).
        out_instance: (H, W) int32 box index per pixel, PIXEL_GROUND or PIXEL_SKY.
        out_depth: (H, W) float64 distance along the pixel ray, metres (inf for sky).
    """
    height, width = out_instance.shape
    fx = intrinsic[0, 0]
    fy = intrinsic[1, 1]
    cx = intrinsic[0, 2]
    cy = intrinsic[1, 2]
    ox = world_from_cam[0, 3]
    oy = world_from_cam[1, 3]
    oz = world_from_cam[2, 3]
    r = world_from_cam[:3, :3]
    lo = street_coords[0] - SIDEWALK_OUTER_M
    hi = street_coords[-1] + SIDEWALK_OUTER_M
    # Exact ground distances on a coarse grid of pixel corners; pixels whose 4 grid corners
    # all see the ground interpolate them (the ground is smooth), the others cast exactly.
    step = GROUND_STEP_PX
    gh = (height + step - 1) // step + 1
    gw = (width + step - 1) // step + 1
    grid_t = np.empty((gh, gw), dtype=np.float64)
    # Unit world ray of every pixel centre, shared by the ground and all box faces.
    rays = np.empty((height, width, 3), dtype=np.float64)
    for v in range(height):
        for u in range(width):
            rays[v, u, 0], rays[v, u, 1], rays[v, u, 2] = _pixel_ray(
                r, fx, fy, cx, cy, u + 0.5, v + 0.5
            )
    for gv in range(gh):
        for gu in range(gw):
            dx, dy, dz = _pixel_ray(r, fx, fy, cx, cy, gu * step, gv * step)
            grid_t[gv, gu] = ray_ground_distance(
                ground_params, ox, oy, oz, dx, dy, dz, MAX_GROUND_DISTANCE_M
            )
    for v in range(height):
        gv = v // step
        fv = (v + 0.5) / step - gv
        for u in range(width):
            gu = u // step
            fu = (u + 0.5) / step - gu
            dx, dy, dz = rays[v, u, 0], rays[v, u, 1], rays[v, u, 2]
            t00 = grid_t[gv, gu]
            t01 = grid_t[gv, gu + 1]
            t10 = grid_t[gv + 1, gu]
            t11 = grid_t[gv + 1, gu + 1]
            if t00 < math.inf and t01 < math.inf and t10 < math.inf and t11 < math.inf:
                t = (1.0 - fv) * ((1.0 - fu) * t00 + fu * t01) + fv * ((1.0 - fu) * t10 + fu * t11)
            elif (
                t00 == math.inf
                and t01 == math.inf
                and t10 == math.inf
                and t11 == math.inf
                and dz > 0
            ):
                t = math.inf
            else:
                t = ray_ground_distance(
                    ground_params, ox, oy, oz, dx, dy, dz, MAX_GROUND_DISTANCE_M
                )
            if t == math.inf:
                f = min(max(dz * 3.0, 0.0), 1.0)
                out_rgb[v, u, 0] = int(190 - 90 * f)
                out_rgb[v, u, 1] = int(210 - 60 * f)
                out_rgb[v, u, 2] = int(235 - 10 * f)
                out_instance[v, u] = PIXEL_SKY
                out_depth[v, u] = math.inf
                continue
            x = ox + t * dx
            y = oy + t * dy
            dmin_x = 1e9
            along_x = 0.0
            for s in street_coords:
                if abs(x - s) < abs(dmin_x):
                    dmin_x = x - s
            dmin_y = 1e9
            for s in street_coords:
                if abs(y - s) < abs(dmin_y):
                    dmin_y = y - s
            in_x = lo <= x <= hi
            in_y = lo <= y <= hi
            noise = _hash01(int(math.floor(x * 5.0)), int(math.floor(y * 5.0)), 7)
            if (abs(dmin_x) <= ROAD_HALF_WIDTH_M and in_y) or (
                abs(dmin_y) <= ROAD_HALF_WIDTH_M and in_x
            ):
                base_r, base_g, base_b = 72.0, 72.0, 78.0
                # Dashed centre line and solid edge lines.
                if abs(dmin_x) <= ROAD_HALF_WIDTH_M and in_y:
                    dist, along_x = abs(dmin_x), y
                else:
                    dist, along_x = abs(dmin_y), x
                dashed = dist < 0.08 and (along_x % 6.0) < 3.0
                edge = abs(dist - (LANE_OFFSET_M * 2.0 + 0.3)) < 0.07
                if dashed or edge:
                    base_r, base_g, base_b = 225.0, 225.0, 215.0
            elif (abs(dmin_x) <= SIDEWALK_OUTER_M and in_y) or (
                abs(dmin_y) <= SIDEWALK_OUTER_M and in_x
            ):
                base_r, base_g, base_b = 150.0, 148.0, 140.0
            else:
                base_r, base_g, base_b = 70.0, 112.0, 55.0
            shade = 0.85 + 0.3 * noise
            haze = math.exp(-t / 300.0)
            out_rgb[v, u, 0] = int(min(255.0, base_r * shade * haze + 190.0 * (1.0 - haze)))
            out_rgb[v, u, 1] = int(min(255.0, base_g * shade * haze + 210.0 * (1.0 - haze)))
            out_rgb[v, u, 2] = int(min(255.0, base_b * shade * haze + 235.0 * (1.0 - haze)))
            out_instance[v, u] = PIXEL_GROUND
            out_depth[v, u] = t
    # Sun direction for the diffuse shading.
    lx, ly, lz = 0.36, 0.48, 0.8
    quad = np.empty((4, 3), dtype=np.float64)
    for k in range(boxes.shape[0]):
        c = math.cos(boxes[k, 3])
        s = math.sin(boxes[k, 3])
        half = (0.5 * boxes[k, 4], 0.5 * boxes[k, 5], 0.5 * boxes[k, 6])
        axes = ((c, s, 0.0), (-s, c, 0.0), (0.0, 0.0, 1.0))
        for face in range(6):
            ax = face // 2
            sign = 1.0 if face % 2 == 0 else -1.0
            nx = sign * axes[ax][0]
            ny = sign * axes[ax][1]
            nz = sign * axes[ax][2]
            fcx = boxes[k, 0] + nx * half[ax]
            fcy = boxes[k, 1] + ny * half[ax]
            fcz = boxes[k, 2] + nz * half[ax]
            if nx * (ox - fcx) + ny * (oy - fcy) + nz * (oz - fcz) <= 0.0:
                continue
            a1 = (ax + 1) % 3
            a2 = (ax + 2) % 3
            e1 = axes[a1]
            e2 = axes[a2]
            h1 = half[a1]
            h2 = half[a2]
            # Projected bounding rectangle of the face, clipped to the part in front of the
            # camera (z >= NEAR_M).
            for corner in range(4):
                s1 = 1.0 if corner == 0 or corner == 3 else -1.0
                s2 = 1.0 if corner < 2 else -1.0
                px = fcx + s1 * h1 * e1[0] + s2 * h2 * e2[0] - ox
                py = fcy + s1 * h1 * e1[1] + s2 * h2 * e2[1] - oy
                pz = fcz + s1 * h1 * e1[2] + s2 * h2 * e2[2] - oz
                quad[corner, 0] = r[0, 0] * px + r[1, 0] * py + r[2, 0] * pz
                quad[corner, 1] = r[0, 1] * px + r[1, 1] * py + r[2, 1] * pz
                quad[corner, 2] = r[0, 2] * px + r[1, 2] * py + r[2, 2] * pz
            umin, umax, vmin, vmax = 1e18, -1e18, 1e18, -1e18
            n_in = 0
            for corner in range(4):
                nxt = (corner + 1) % 4
                za = quad[corner, 2]
                zb = quad[nxt, 2]
                if za >= NEAR_M:
                    uu = fx * quad[corner, 0] / za + cx
                    vv = fy * quad[corner, 1] / za + cy
                    umin, umax = min(umin, uu), max(umax, uu)
                    vmin, vmax = min(vmin, vv), max(vmax, vv)
                    n_in += 1
                if (za >= NEAR_M) != (zb >= NEAR_M):
                    f = (NEAR_M - za) / (zb - za)
                    xi = quad[corner, 0] + f * (quad[nxt, 0] - quad[corner, 0])
                    yi = quad[corner, 1] + f * (quad[nxt, 1] - quad[corner, 1])
                    uu = fx * xi / NEAR_M + cx
                    vv = fy * yi / NEAR_M + cy
                    umin, umax = min(umin, uu), max(umax, uu)
                    vmin, vmax = min(vmin, vv), max(vmax, vv)
                    n_in += 1
            if n_in == 0:
                continue
            if umax < 0 or vmax < 0 or umin > width - 1 or vmin > height - 1:
                continue
            u0 = max(0, int(math.floor(umin)))
            u1 = min(width - 1, int(math.ceil(umax)))
            v0 = max(0, int(math.floor(vmin)))
            v1 = min(height - 1, int(math.ceil(vmax)))
            lambert = max(0.0, nx * lx + ny * ly + nz * lz)
            shade = 0.45 + 0.55 * lambert
            for v in range(v0, v1 + 1):
                for u in range(u0, u1 + 1):
                    dx, dy, dz = rays[v, u, 0], rays[v, u, 1], rays[v, u, 2]
                    denom = nx * dx + ny * dy + nz * dz
                    if denom >= 0.0:
                        continue
                    t = (nx * (fcx - ox) + ny * (fcy - oy) + nz * (fcz - oz)) / denom
                    if t <= 0.0 or t >= out_depth[v, u]:
                        continue
                    qx = ox + t * dx - fcx
                    qy = oy + t * dy - fcy
                    qz = oz + t * dz - fcz
                    c1 = qx * e1[0] + qy * e1[1] + qz * e1[2]
                    c2 = qx * e2[0] + qy * e2[1] + qz * e2[2]
                    if abs(c1) > h1 or abs(c2) > h2:
                        continue
                    tex = 0.88 + 0.24 * _hash01(
                        int(math.floor(c1 * 4.0)), int(math.floor(c2 * 4.0)), k * 6 + face
                    )
                    f = shade * tex
                    if box_material[k] == MATERIAL_BUILDING and ax != 2:
                        wu = (c1 + h1) % 3.0
                        wv = (c2 + h2) % 3.2
                        if 0.8 < wu < 2.2 and 1.0 < wv < 2.4 and c2 + h2 > 1.5:
                            f *= 0.45
                    haze = math.exp(-t / 300.0)
                    out_rgb[v, u, 0] = int(min(255.0, box_rgb[k, 0] * f * haze + 190 * (1 - haze)))
                    out_rgb[v, u, 1] = int(min(255.0, box_rgb[k, 1] * f * haze + 210 * (1 - haze)))
                    out_rgb[v, u, 2] = int(min(255.0, box_rgb[k, 2] * f * haze + 235 * (1 - haze)))
                    out_instance[v, u] = k
                    out_depth[v, u] = t


def render_image(
    *,
    intrinsic: NDArray[np.float64],
    world_from_cam: NDArray[np.float64],
    image_size_px: tuple[int, int],
    boxes: NDArray[np.float64],
    box_rgb: NDArray[np.float64],
    box_material: NDArray[np.int64],
    ground_params: NDArray[np.float64],
    street_coords_m: NDArray[np.float64],
    max_distance_m: float = 150.0,
) -> tuple[NDArray[np.uint8], NDArray[np.int32]]:
    """Render one camera image.

    Args:
        intrinsic: (3, 3) float64 intrinsic of the image size.
        world_from_cam: (4, 4) float64 camera pose.
        image_size_px: (width, height).
        boxes: (K, 7) float64 (cx, cy, cz, yaw, length, width, height) world.
        box_rgb: (K, 3) float64 colours. box_material: (K,) int64 (-1 for objects).
        ground_params, street_coords_m: the static world.
        max_distance_m: boxes farther than this from the camera are skipped.

    Returns:
        (H, W, 3) uint8 RGB image and (H, W) int32 instance mask (index into ``boxes``,
        PIXEL_GROUND or PIXEL_SKY).
    """
    width, height = image_size_px
    num_boxes = len(boxes)
    for name, value, shape in (
        ("intrinsic", intrinsic, (3, 3)),
        ("world_from_cam", world_from_cam, (4, 4)),
        ("boxes", boxes, (num_boxes, 7)),
        ("box_rgb", box_rgb, (num_boxes, 3)),
        ("box_material", box_material, (num_boxes,)),
    ):
        if np.shape(value) != shape:
            raise ValueError(f"{name} must have shape {shape}, got {np.shape(value)}")
    if width < 1 or height < 1:
        raise ValueError(f"image_size_px must be positive, got {image_size_px}")
    boxes = np.asarray(boxes, dtype=np.float64)
    cam = world_from_cam[:3, 3]
    rel = boxes[:, :3] - cam
    dist = np.linalg.norm(rel[:, :2], axis=1)
    radius = 0.5 * np.linalg.norm(boxes[:, 4:7], axis=1)
    cam_xyz = rel @ world_from_cam[:3, :3]  # box centres in the camera frame
    fx, cx = float(intrinsic[0, 0]), float(intrinsic[0, 2])
    # Bounding spheres against the left and right planes of the view frustum.
    left = (fx * cam_xyz[:, 0] + cx * cam_xyz[:, 2]) / math.hypot(fx, cx)
    right = (-fx * cam_xyz[:, 0] + (width - cx) * cam_xyz[:, 2]) / math.hypot(fx, width - cx)
    keep = (
        (dist - radius < max_distance_m)
        & (cam_xyz[:, 2] > -radius)
        & (left > -radius)
        & (right > -radius)
    )
    # Nearest first, so that the z-test rejects hidden faces before they are shaded.
    idx = np.nonzero(keep)[0]
    idx = idx[np.argsort(dist[idx] - radius[idx], kind="stable")]
    rgb = np.empty((height, width, 3), dtype=np.uint8)
    instance = np.empty((height, width), dtype=np.int32)
    depth = np.empty((height, width), dtype=np.float64)
    render_kernel(
        np.ascontiguousarray(intrinsic, dtype=np.float64),
        np.ascontiguousarray(world_from_cam, dtype=np.float64),
        np.ascontiguousarray(boxes[idx]),
        np.ascontiguousarray(box_rgb[idx], dtype=np.float64),
        np.ascontiguousarray(box_material[idx], dtype=np.int64),
        np.ascontiguousarray(ground_params, dtype=np.float64),
        np.ascontiguousarray(street_coords_m, dtype=np.float64),
        rgb,
        instance,
        depth,
    )
    lookup = np.concatenate([idx, [0]]).astype(np.int32)
    mapped = np.where(instance >= 0, lookup[np.maximum(instance, 0)], instance).astype(np.int32)
    return rgb, mapped


def render_instance_numpy(
    *,
    intrinsic: NDArray[np.float64],
    world_from_cam: NDArray[np.float64],
    image_size_px: tuple[int, int],
    boxes: NDArray[np.float64],
    ground_params: NDArray[np.float64],
) -> tuple[NDArray[np.int32], NDArray[np.float64]]:
    """Plain-numpy twin of the geometry of :func:`render_kernel`: every pixel ray is cast
    exactly against the ground and every box (slab test), without culling or interpolation.

    Returns:
        (H, W) int32 instance mask (box index, PIXEL_GROUND, PIXEL_SKY) and (H, W) float64
        distance along each pixel ray (inf for sky).
    """
    from dogm_pipeline.synthetic.ground import ray_ground_distance_numpy
    from dogm_pipeline.synthetic.raycast import ray_box_entry_numpy

    width, height = image_size_px
    u, v = np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)
    k = np.asarray(intrinsic, dtype=np.float64)
    cam = np.stack([(u - k[0, 2]) / k[0, 0], (v - k[1, 2]) / k[1, 1], np.ones_like(u)], axis=-1)
    dirs = cam.reshape(-1, 3) @ world_from_cam[:3, :3].T
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    origins = np.broadcast_to(world_from_cam[:3, 3], dirs.shape)
    depth = ray_ground_distance_numpy(ground_params, origins, dirs, MAX_GROUND_DISTANCE_M)
    instance = np.where(np.isfinite(depth), PIXEL_GROUND, PIXEL_SKY).astype(np.int32)
    for i, box in enumerate(np.asarray(boxes, dtype=np.float64).reshape(-1, 7)):
        t, _ = ray_box_entry_numpy(origins, dirs, np.broadcast_to(box, (len(dirs), 7)))
        closer = t < depth
        depth = np.where(closer, t, depth)
        instance = np.where(closer, i, instance).astype(np.int32)
    return instance.reshape(height, width), depth.reshape(height, width)
