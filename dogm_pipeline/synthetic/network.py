"""The static world: a grid of streets, the map mask and the static structures beside them.

World frame: x east, y north, metres; every coordinate is positive so that the nuScenes map
mask (0.1 m per pixel, origin at the bottom-left pixel) covers the whole world. Traffic keeps
left (Singapore).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from dogm_pipeline.synthetic.ground import ground_height_m, make_ground_params

NUM_STREETS = 5
STREET_SPACING_M = 70.0
#: First street's coordinate; also the margin between the outer streets and the map's edge.
FIRST_STREET_M = 70.0
ROAD_HALF_WIDTH_M = 7.0
SIDEWALK_OUTER_M = 10.0
LANE_OFFSET_M = 1.9
PARKING_OFFSET_M = 5.6
SIDEWALK_OFFSET_M = 8.5
POLE_OFFSET_M = 7.45
#: Corner radius of the street centrelines at a turn.
TURN_RADIUS_M = 12.0
MAP_RESOLUTION_M = 0.1

#: Material ids of static boxes (camera colours and LiDAR intensities key on them).
MATERIAL_BUILDING = 0
MATERIAL_WALL = 1
MATERIAL_POLE = 2
#: porous (LiDAR rays stop inside it at a random depth, or pass through): hedges, tree crowns
MATERIAL_VEGETATION = 3
#: small solid street furniture: bollards, bins, bicycle racks
MATERIAL_CLUTTER = 4
#: hedges and tree crowns stand this far from the street centreline (the sidewalk's outer
#: edge), clutter this far (its kerb side, clear of the pedestrians at SIDEWALK_OFFSET_M)
VEGETATION_OFFSET_M = 9.4
CLUTTER_OFFSET_M = 7.3


@dataclass(frozen=True, kw_only=True)
class StaticWorld:
    """Everything in a world that never moves.

    Attributes:
        street_coords_m: (NUM_STREETS,) float64, x of the north-south streets and y of the
            east-west streets (the grid is square), world metres.
        extent_m: side of the square world, metres (the map covers [0, extent_m]^2).
        ground_params: see :mod:`dogm_pipeline.synthetic.ground`.
        static_boxes: (S, 6) float64 (x, y, yaw, length, width, height) world metres/radians;
            length along yaw.
        static_z_m: (S,) float64 box centre height (boxes are sunk 1 m into the ground so that
            slopes leave no gap; ``height`` is the full box height).
        static_material: (S,) int32, MATERIAL_* of each box.
    """

    street_coords_m: NDArray[np.float64]
    extent_m: float
    ground_params: NDArray[np.float64]
    static_boxes: NDArray[np.float64]
    static_z_m: NDArray[np.float64]
    static_material: NDArray[np.int32]


def build_static_world(rng: np.random.Generator) -> StaticWorld:
    """A seeded street grid with buildings, walls and poles."""
    ground_params = make_ground_params(rng)
    streets = FIRST_STREET_M + STREET_SPACING_M * np.arange(NUM_STREETS, dtype=np.float64)
    extent_m = float(streets[-1] + FIRST_STREET_M)
    boxes: list[tuple[float, float, float, float, float, float]] = []
    material: list[int] = []
    edges = np.concatenate([[0.0], streets, [extent_m]])
    for i in range(len(edges) - 1):
        for j in range(len(edges) - 1):
            _add_block(
                rng, (edges[i], edges[i + 1], edges[j], edges[j + 1]), extent_m, boxes, material
            )
    for street in streets:
        for side in (-1.0, 1.0):
            for along in _pole_positions(rng, streets):
                # Poles on both axes: beside the north-south and the east-west streets.
                boxes.append((street + side * POLE_OFFSET_M, along, 0.0, 0.25, 0.25, 6.0))
                material.append(MATERIAL_POLE)
                boxes.append((along, street + side * POLE_OFFSET_M, 0.0, 0.25, 0.25, 6.0))
                material.append(MATERIAL_POLE)
    arr = np.array(boxes, dtype=np.float64).reshape(-1, 6)
    sink_m = np.where(np.array(material) == MATERIAL_POLE, 0.3, 1.0)
    z_ground = ground_height_m(ground_params, arr[:, 0], arr[:, 1])
    arr[:, 5] += sink_m
    static_z = z_ground - sink_m + 0.5 * arr[:, 5]
    return StaticWorld(
        street_coords_m=streets,
        extent_m=extent_m,
        ground_params=ground_params,
        static_boxes=arr,
        static_z_m=np.asarray(static_z, dtype=np.float64),
        static_material=np.array(material, dtype=np.int32),
    )


def _add_block(
    rng: np.random.Generator,
    block: tuple[float, float, float, float],
    extent_m: float,
    boxes: list[tuple[float, float, float, float, float, float]],
    material: list[int],
) -> None:
    """Buildings (or walls) on the 2 x 2 lots of a block (x0, x1, y0, y1) between streets."""
    x0, x1, y0, y1 = block
    inset = SIDEWALK_OUTER_M + 1.0
    bx0 = x0 + inset if x0 > 0.0 else x0 + 5.0
    bx1 = x1 - inset if x1 < extent_m else x1 - 5.0
    by0 = y0 + inset if y0 > 0.0 else y0 + 5.0
    by1 = y1 - inset if y1 < extent_m else y1 - 5.0
    xm = 0.5 * (bx0 + bx1) + rng.uniform(-6.0, 6.0)
    ym = 0.5 * (by0 + by1) + rng.uniform(-6.0, 6.0)
    for lx0, lx1 in ((bx0, xm - 1.5), (xm + 1.5, bx1)):
        for ly0, ly1 in ((by0, ym - 1.5), (ym + 1.5, by1)):
            if rng.uniform() < 0.2:
                # An empty lot behind a wall along its street side.
                height = rng.uniform(1.2, 2.5)
                boxes.append((0.5 * (lx0 + lx1), ly0 + 0.15, 0.0, lx1 - lx0, 0.3, height))
                material.append(MATERIAL_WALL)
                boxes.append((lx0 + 0.15, 0.5 * (ly0 + ly1), 0.0, 0.3, ly1 - ly0, height))
                material.append(MATERIAL_WALL)
                continue
            s = rng.uniform(0.0, 3.0, size=4)
            cx0, cx1, cy0, cy1 = lx0 + s[0], lx1 - s[1], ly0 + s[2], ly1 - s[3]
            if cx1 - cx0 < 4.0 or cy1 - cy0 < 4.0:
                continue
            height = rng.uniform(5.0, 25.0)
            boxes.append((0.5 * (cx0 + cx1), 0.5 * (cy0 + cy1), 0.0, cx1 - cx0, cy1 - cy0, height))
            material.append(MATERIAL_BUILDING)


def _pole_positions(rng: np.random.Generator, streets: NDArray[np.float64]) -> list[float]:
    """Positions along a street, every 18-26 m, away from the intersections."""
    out: list[float] = []
    # Only where the street runs: between the sidewalk ends of the outermost cross streets.
    along = float(streets[0]) - SIDEWALK_OUTER_M + 1.0
    while along < float(streets[-1]) + SIDEWALK_OUTER_M - 1.0:
        if np.min(np.abs(streets - along)) > SIDEWALK_OUTER_M + 2.0:
            out.append(float(along))
        along += rng.uniform(18.0, 26.0)
    return out


def surface_class(world: StaticWorld, x_m: NDArray[np.float64], y_m: NDArray[np.float64]):
    """(N,) int8 surface under world points: 0 road, 1 sidewalk, 2 block (off the network)."""
    streets = world.street_coords_m
    lo, hi = streets[0] - SIDEWALK_OUTER_M, streets[-1] + SIDEWALK_OUTER_M
    dx = np.min(np.abs(np.asarray(x_m)[..., None] - streets), axis=-1)
    dy = np.min(np.abs(np.asarray(y_m)[..., None] - streets), axis=-1)
    inside_x = (np.asarray(x_m) >= lo) & (np.asarray(x_m) <= hi)
    inside_y = (np.asarray(y_m) >= lo) & (np.asarray(y_m) <= hi)
    on_ns = (dx <= ROAD_HALF_WIDTH_M) & inside_y
    on_ew = (dy <= ROAD_HALF_WIDTH_M) & inside_x
    side_ns = (dx <= SIDEWALK_OUTER_M) & inside_y
    side_ew = (dy <= SIDEWALK_OUTER_M) & inside_x
    out = np.full(np.shape(dx), 2, dtype=np.int8)
    out[side_ns | side_ew] = 1
    out[on_ns | on_ew] = 0
    return out


def map_mask(world: StaticWorld) -> NDArray[np.uint8]:
    """(H, W) uint8 semantic-prior mask of nuScenes (255 on roads and sidewalks, else 0).

    Pixel (row, col) covers world x = col * 0.1 m, y = extent - row * 0.1 m, which is the
    devkit's ``MapMask`` convention at its native 0.1 m resolution.
    """
    size_px = int(round(world.extent_m / MAP_RESOLUTION_M))
    mask = np.zeros((size_px, size_px), dtype=np.uint8)
    lo = world.street_coords_m[0] - SIDEWALK_OUTER_M
    hi = world.street_coords_m[-1] + SIDEWALK_OUTER_M
    for c in world.street_coords_m:
        a = int(round((c - SIDEWALK_OUTER_M) / MAP_RESOLUTION_M))
        b = int(round((c + SIDEWALK_OUTER_M) / MAP_RESOLUTION_M))
        lo_px = int(round(lo / MAP_RESOLUTION_M))
        hi_px = int(round(hi / MAP_RESOLUTION_M))
        mask[size_px - hi_px : size_px - lo_px, a:b] = 255  # north-south street
        mask[size_px - b : size_px - a, lo_px:hi_px] = 255  # east-west street
    return mask


def add_vegetation_and_clutter(
    world: StaticWorld,
    rng: np.random.Generator,
    *,
    vegetation_spacing_m: float,
    clutter_spacing_m: float,
) -> StaticWorld:
    """The world with porous vegetation and small solid clutter along every sidewalk.

    Along both sides of every street, one item every U(0.5, 1.5) x spacing metres (none
    where the spacing is 0), away from the intersections: vegetation is a hedge
    (U(3, 10) m long, 0.6-1.2 m deep, 0.8-1.6 m high) or a tree (a solid 0.3 m trunk and a
    porous 3 x 3 m crown from 2.2 to U(4, 6) m) at the sidewalk's outer edge; clutter is a
    bollard, a bin or a bicycle rack on the sidewalk.
    """
    new: list[tuple[float, float, float, float, float, float]] = []
    z_bottom: list[float] = []
    material: list[int] = []
    streets = world.street_coords_m
    lo = float(streets[0]) - SIDEWALK_OUTER_M + 1.0
    hi = float(streets[-1]) + SIDEWALK_OUTER_M - 1.0

    def positions(spacing: float) -> list[float]:
        out: list[float] = []
        if spacing <= 0.0:
            return out
        along = lo + rng.uniform(0.0, spacing)
        while along < hi:
            if np.min(np.abs(streets - along)) > SIDEWALK_OUTER_M + 1.5:
                out.append(float(along))
            along += rng.uniform(0.5, 1.5) * spacing
        return out

    for street in streets:
        for side in (-1.0, 1.0):
            for axis in (0, 1):  # north-south streets (x = street) and east-west ones
                for along in positions(vegetation_spacing_m):
                    off = float(street + side * VEGETATION_OFFSET_M)
                    if rng.uniform() < 0.6:  # a hedge along the street
                        length = rng.uniform(3.0, 10.0)
                        depth = rng.uniform(0.6, 1.2)
                        height = rng.uniform(0.8, 1.6)
                        dims = (depth, length) if axis == 0 else (length, depth)
                        new.append((*_xy(axis, off, along), 0.0, *dims, height))
                        z_bottom.append(0.0)
                        material.append(MATERIAL_VEGETATION)
                    else:  # a tree: trunk and crown
                        new.append((*_xy(axis, off, along), 0.0, 0.3, 0.3, 2.4))
                        z_bottom.append(0.0)
                        material.append(MATERIAL_POLE)
                        top = rng.uniform(4.0, 6.0)
                        new.append((*_xy(axis, off, along), 0.0, 3.0, 3.0, top - 2.2))
                        z_bottom.append(2.2)
                        material.append(MATERIAL_VEGETATION)
                for along in positions(clutter_spacing_m):
                    off = float(street + side * CLUTTER_OFFSET_M)
                    kind = rng.integers(0, 3)
                    if kind == 0:  # bollard
                        dims3 = (0.2, 0.2, 0.9)
                    elif kind == 1:  # bin
                        dims3 = (0.6, 0.6, 1.0)
                    else:  # bicycle rack with bicycles
                        dims3 = (0.5, 2.0, 1.0) if axis == 0 else (2.0, 0.5, 1.0)
                    new.append((*_xy(axis, off, along), 0.0, *dims3))
                    z_bottom.append(0.0)
                    material.append(MATERIAL_CLUTTER)
    if not new:
        return world
    arr = np.array(new, dtype=np.float64).reshape(-1, 6)
    bottom = np.array(z_bottom)
    z_ground = ground_height_m(world.ground_params, arr[:, 0], arr[:, 1])
    # items that stand on the ground are sunk like the poles, crowns float at their height
    sink = np.where(bottom > 0.0, 0.0, 0.3)
    arr[:, 5] += sink
    static_z = z_ground + bottom - sink + 0.5 * arr[:, 5]
    return StaticWorld(
        street_coords_m=world.street_coords_m,
        extent_m=world.extent_m,
        ground_params=world.ground_params,
        static_boxes=np.concatenate([world.static_boxes, arr]),
        static_z_m=np.concatenate([world.static_z_m, static_z]),
        static_material=np.concatenate([world.static_material, np.array(material, dtype=np.int32)]),
    )


def _xy(axis: int, offset_m: float, along_m: float) -> tuple[float, float]:
    """World (x, y) of a point ``offset_m`` across the street axis and ``along_m`` along it
    (axis 0: a north-south street at x = offset, 1: an east-west one at y = offset)."""
    return (offset_m, along_m) if axis == 0 else (along_m, offset_m)
