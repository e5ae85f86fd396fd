"""Random street scenes: geometry, materials, camera and sun (no rendering here).

World coordinates are metres with X to the right of the road, Y up and Z along the road
(forward). The ground is the plane Y = 0; the road is the strip |X| <= ``road_half``,
sidewalks follow it, buildings stand beyond them. A scene is a list of primitives:

- axis-aligned boxes (buildings with windows, cars, cabins, walls, hedges, lamp arms, signs),
- vertical cylinders (poles, tree trunks),
- ellipsoids (tree canopies, bushes),

plus the ground's paint (lane lines, arrows, crosswalks) as rectangles and triangles in
the (X, Z) plane. Every primitive refers to materials of :class:`Materials`: a linear
visible albedo (RGB), a reflectance at the LiDAR wavelength (905 nm, from the measured
table of :mod:`liet.data.synthetic.nir`, drawn jointly with the albedo where the two are
physically linked) and texture settings.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from liet.data.synthetic.nir import nir_class_of, nir_reflectance

__all__ = ["Camera", "Materials", "Scene", "sample_scene"]

# Material kinds (the "class" of a material; several instances may share a kind).
KINDS: tuple[str, ...] = (
    "sky",
    "asphalt",
    "paint_white",
    "paint_yellow",
    "sidewalk",
    "curb",
    "grass",
    "plaza",
    "wall",
    "roof",
    "glass",
    "car",
    "pole",
    "trunk",
    "foliage",
    "sign",
    "brick",
)
KIND_ID = {k: i for i, k in enumerate(KINDS)}


@dataclass
class Materials:
    """A table of materials; index 0 is the sky.

    Attributes (M = number of materials):
        albedo: (M, 3) linear RGB albedo in (0, 1).
        nir: (M,) reflectance at 905 nm in [0, 1] (Lambertian-equivalent, what a calibrated
            LiDAR reports as reflectivity; 0 for the sky).
        nir_class: (M,) its class in :data:`liet.data.synthetic.nir.NIR_CLASSES`.
        tex_amp: (M,) relative amplitude of the albedo texture (albedo * (1 + amp * noise)).
        tex_freq: (M,) texture frequency in cycles per metre (roughly).
        kind: (M,) index into :data:`KINDS`.
    """

    albedo: list[tuple[float, float, float]] = field(default_factory=list)
    nir: list[float] = field(default_factory=list)
    nir_class: list[str] = field(default_factory=list)
    tex_amp: list[float] = field(default_factory=list)
    tex_freq: list[float] = field(default_factory=list)
    kind: list[int] = field(default_factory=list)

    def add(
        self, kind: str, albedo: tuple[float, float, float], nir_t: float, amp: float, freq: float
    ) -> int:
        """Append a material; returns its index.

        Args:
            kind: one of :data:`KINDS`.
            albedo: linear RGB, clipped to [0.01, 0.92].
            nir_t: a uniform draw in [0, 1) placing the 905 nm reflectance within the
                material's class (:func:`liet.data.synthetic.nir.nir_reflectance`).
            amp, freq: texture amplitude and frequency.
        """
        r, g, b = (min(max(float(c), 0.01), 0.92) for c in albedo)
        self.albedo.append((r, g, b))
        self.nir.append(nir_reflectance(kind, (r, g, b), float(nir_t)))
        self.nir_class.append(nir_class_of(kind, (r, g, b)))
        self.tex_amp.append(float(amp))
        self.tex_freq.append(float(freq))
        self.kind.append(KIND_ID[kind])
        return len(self.kind) - 1

    def arrays(self) -> dict[str, np.ndarray]:
        """The table as float32 / int arrays."""
        return {
            "albedo": np.asarray(self.albedo, np.float32),
            "nir": np.asarray(self.nir, np.float32),
            "tex_amp": np.asarray(self.tex_amp, np.float32),
            "tex_freq": np.asarray(self.tex_freq, np.float32),
            "kind": np.asarray(self.kind, np.int16),
        }


@dataclass
class Camera:
    """A pinhole camera. Pixel (row i, col j) looks along
    ``forward + (j + 0.5 - cx) / f * right - (i + 0.5 - cy) / f * up``."""

    position: np.ndarray  # (3,)
    forward: np.ndarray  # (3,) unit
    right: np.ndarray  # (3,) unit
    up: np.ndarray  # (3,) unit
    focal: float  # pixels
    cx: float
    cy: float
    height: int
    width: int
    yaw: float  # radians, rotation of the view about +Y


@dataclass
class Scene:
    """Everything the renderer needs, as plain arrays (see the module docstring)."""

    camera: Camera
    sun: np.ndarray  # (3,) unit vector towards the sun
    ambient: np.ndarray  # (3,) sky ambient colour (cool)
    sun_color: np.ndarray  # (3,) sun colour (warm); ambient + sun_color <= 1 per channel
    materials: Materials
    # boxes
    box_lo: np.ndarray  # (Nb, 3)
    box_hi: np.ndarray  # (Nb, 3)
    box_side: np.ndarray  # (Nb,) material of vertical faces and the bottom
    box_top: np.ndarray  # (Nb,) material of the top face
    box_glass: np.ndarray  # (Nb,) material of windows, -1 for none
    box_windows: np.ndarray  # (Nb, 5) floor height, window height, sill, spacing, window width
    # vertical cylinders
    cyl: np.ndarray  # (Nc, 5) cx, cz, radius, y0, y1
    cyl_mat: np.ndarray  # (Nc,)
    # ellipsoids
    ell: np.ndarray  # (Ne, 6) cx, cy, cz, rx, ry, rz
    ell_mat: np.ndarray  # (Ne,)
    # ground
    road_half: float
    sidewalk: float  # sidewalk width
    ground_mats: dict[str, int]  # asphalt, sidewalk, curb, verge_left, verge_right
    paint_rects: np.ndarray  # (Np, 7) x0, x1, z0, z1, period (0 = solid), dash length, material
    paint_tris: np.ndarray  # (Nt, 7) three (x, z) vertices + material
    sky_colors: np.ndarray  # (2, 3) horizon and zenith albedo of the sky


def _hsv_color(
    rng: np.random.Generator, h: float, s: float, v: float
) -> tuple[float, float, float]:
    """HSV (all in [0, 1]) -> linear RGB triple."""
    h = (h % 1.0) * 6.0
    i = int(h)
    f = h - i
    p, q, t = v * (1 - s), v * (1 - s * f), v * (1 - s * (1 - f))
    rgb = [(v, t, p), (q, v, p), (p, v, t), (p, q, v), (t, p, v), (v, p, q)][i % 6]
    return (float(rgb[0]), float(rgb[1]), float(rgb[2]))


_WALL_PALETTE = (  # (hue, saturation, value, kind) of common facades, linear value
    (0.08, 0.25, 0.55, "wall"),
    (0.07, 0.45, 0.30, "brick"),  # terracotta / tan-red brick
    (0.02, 0.55, 0.18, "brick"),  # dark red building brick
    (0.10, 0.15, 0.70, "wall"),
    (0.58, 0.05, 0.45, "wall"),
    (0.0, 0.0, 0.60, "wall"),
    (0.12, 0.35, 0.45, "wall"),
    (0.55, 0.20, 0.35, "wall"),
    (0.0, 0.0, 0.28, "wall"),
    (0.95, 0.30, 0.35, "wall"),
)
_CAR_PALETTE = (
    (0.0, 0.0, 0.75),
    (0.0, 0.0, 0.03),
    (0.0, 0.0, 0.35),
    (0.0, 0.85, 0.35),
    (0.6, 0.8, 0.18),
    (0.0, 0.0, 0.55),
    (0.33, 0.6, 0.10),
    (0.12, 0.8, 0.55),
    (0.58, 0.3, 0.30),
)


@dataclass
class _Road:
    """The road layout of a scene: lanes, ground materials and the paint on the ground."""

    n_lanes: int
    lane_w: float
    road_half: float
    sidewalk: float
    ground_mats: dict[str, int]
    paint_rects: list[list[float]] = field(default_factory=list)
    paint_tris: list[list[float]] = field(default_factory=list)

    @property
    def centre_lane(self) -> int:
        return self.n_lanes // 2

    def lane_centre(self, lane: int) -> float:
        return -self.road_half + (lane + 0.5) * self.lane_w


@dataclass
class _StreetMaterials:
    """Materials shared by the objects of one scene."""

    glass: int
    roof: int
    foliage: list[int]
    trunk: int
    pole: int


@dataclass
class _Primitives:
    """The growing lists of boxes, cylinders and ellipsoids of a scene (rows as in :class:`Scene`).

    Box rows are lo (3), hi (3), side, top, glass material and the 5 window parameters.
    """

    boxes: list[list[float]] = field(default_factory=list)
    cyls: list[list[float]] = field(default_factory=list)  # cx, cz, r, y0, y1, mat
    ells: list[list[float]] = field(default_factory=list)  # c(3), r(3), mat

    def add_box(self, lo, hi, side, top=None, glass_mat=-1, windows=(0, 0, 0, 0, 0)) -> None:
        self.boxes.append([*lo, *hi, side, side if top is None else top, glass_mat, *windows])

    def add_tree(
        self, rng: np.random.Generator, street: _StreetMaterials, x: float, z: float, scale: float
    ) -> None:
        """A trunk (cylinder) under a canopy (ellipsoid)."""
        u = rng.uniform
        th = u(1.8, 3.2) * scale
        self.cyls.append([x, z, u(0.12, 0.25) * scale, 0.0, th + 0.5, street.trunk])
        rx = u(1.3, 2.8) * scale
        ry = u(1.4, 3.2) * scale
        self.ells.append(
            [x, th + ry * 0.8, z, rx, ry, rx * u(0.8, 1.2), street.foliage[int(rng.integers(2))]]
        )


def sample_scene(rng: np.random.Generator, height: int, width: int) -> Scene:
    """Draw one random street scene seen by a ``height`` x ``width`` camera.

    The draws happen in a fixed order (road, camera, object materials, both roadsides,
    cars, light), so that a seed always gives the same scene.
    """
    mats = Materials()
    sky = mats.add("sky", (0.5, 0.6, 0.8), 0.0, 0.0, 0.0)  # no LiDAR return: rho = 0
    assert sky == 0  # the renderer relies on it
    road = _sample_road(rng, mats)
    camera, cam_lane = _sample_camera(rng, road, height, width)
    street = _street_materials(rng, mats)
    prims = _Primitives()
    for side in (-1.0, 1.0):
        _sample_roadside(rng, mats, prims, road, street, side)
    _sample_cars(rng, mats, prims, road, street, cam_lane)
    sun, ambient, sun_color, sky_colors = _sample_light(rng)
    return _assemble(camera, sun, ambient, sun_color, sky_colors, mats, road, prims)


# --- road and ground -------------------------------------------------------------------


def _sample_road(rng: np.random.Generator, mats: Materials) -> _Road:
    """Lanes, the ground materials (asphalt, sidewalk, curb, verges) and the road paint."""
    u = rng.uniform
    n_lanes = int(rng.choice([2, 2, 3, 4]))
    lane_w = u(3.1, 3.7)
    road = _Road(n_lanes, lane_w, n_lanes * lane_w / 2, u(1.8, 4.5), {})
    white, yellow = _ground_materials(rng, mats, road)
    _lane_lines(rng, road, white, yellow)
    _arrows(rng, road, white)
    _crosswalk(rng, road, white)
    return road


def _ground_materials(rng: np.random.Generator, mats: Materials, road: _Road) -> tuple[int, int]:
    """Fill ``road.ground_mats``; returns the white and yellow paint materials."""
    u = rng.uniform
    g = u(0.05, 0.10)
    asphalt = mats.add(
        "asphalt", (g, g * u(0.97, 1.02), g * u(0.98, 1.06)), rng.random(), 0.07, 1.3
    )
    sw = u(0.22, 0.42)
    sidewalk_mat = mats.add(
        "sidewalk", (sw, sw * u(0.93, 1.0), sw * u(0.85, 0.98)), rng.random(), 0.05, 0.8
    )
    cb = min(sw * u(1.1, 1.4), 0.6)
    curb = mats.add("curb", (cb, cb, cb * 0.97), rng.random(), 0.03, 1.0)
    white = mats.add("paint_white", (u(0.55, 0.7),) * 3, rng.random(), 0.03, 1.5)
    yellow = mats.add(
        "paint_yellow", (u(0.55, 0.7), u(0.35, 0.45), u(0.03, 0.08)), rng.random(), 0.03, 1.5
    )
    verge = []
    for _ in range(2):
        if rng.random() < 0.5:
            verge.append(
                mats.add(
                    "grass", (u(0.04, 0.08), u(0.10, 0.18), u(0.02, 0.05)), rng.random(), 0.12, 0.7
                )
            )
        else:
            p = u(0.15, 0.35)
            verge.append(
                mats.add("plaza", (p * u(0.95, 1.1), p, p * u(0.85, 1.0)), rng.random(), 0.06, 0.6)
            )
    road.ground_mats.update(
        asphalt=asphalt,
        sidewalk=sidewalk_mat,
        curb=curb,
        verge_left=verge[0],
        verge_right=verge[1],
    )
    return white, yellow


_Z_FAR = 160.0  # where the painted lines end (metres)


def _lane_lines(rng: np.random.Generator, road: _Road, white: int, yellow: int) -> None:
    """Edge lines, the centre line (yellow, maybe double) and dashed white lane lines."""
    u = rng.uniform
    rects = road.paint_rects
    line_w = u(0.12, 0.18)
    for s in (-1, 1):
        x = s * (road.road_half - 0.35)
        rects.append([x - line_w / 2, x + line_w / 2, -30, _Z_FAR, 0, 0, white])
    for k in range(1, road.n_lanes):
        x = -road.road_half + k * road.lane_w
        if k == road.centre_lane and road.n_lanes >= 2 and rng.random() < 0.6:
            for off in (-0.12, 0.12) if rng.random() < 0.5 else (0.0,):
                rects.append(
                    [x + off - line_w / 2, x + off + line_w / 2, -30, _Z_FAR, 0, 0, yellow]
                )
        else:
            period = u(8.0, 12.0)
            rects.append(
                [x - line_w / 2, x + line_w / 2, -30, _Z_FAR, period, period * u(0.3, 0.5), white]
            )


def _arrows(rng: np.random.Generator, road: _Road, white: int) -> None:
    """Arrows in some lanes, pointing along the traffic, some with a turn branch."""
    u = rng.uniform
    rects, tris = road.paint_rects, road.paint_tris
    for lane in range(road.n_lanes):
        if rng.random() >= 0.55:
            continue
        xc = road.lane_centre(lane)
        z0 = u(7.0, 35.0)
        direction = 1.0 if lane >= road.centre_lane else -1.0
        shaft, head = u(2.5, 4.0), u(1.3, 1.8)
        zs, ze = (z0, z0 + shaft) if direction > 0 else (z0 + head, z0 + head + shaft)
        rects.append([xc - 0.13, xc + 0.13, zs, ze, 0, 0, white])
        tip = ze + head if direction > 0 else zs - head
        base = ze if direction > 0 else zs
        tris.append([xc - 0.45, base, xc + 0.45, base, xc, tip, white])
        if rng.random() < 0.35:  # a turn branch
            side = rng.choice([-1.0, 1.0])
            zb = zs + shaft * 0.55
            xb = xc + side * 0.9
            rects.append([min(xc, xb), max(xc, xb), zb, zb + 0.26, 0, 0, white])
            tris.append([xb, zb - 0.35, xb, zb + 0.61, xc + side * 1.5, zb + 0.13, white])


def _crosswalk(rng: np.random.Generator, road: _Road, white: int) -> None:
    """A zebra crossing over the whole road, in some scenes."""
    u = rng.uniform
    if rng.random() >= 0.3:
        return
    zc = u(14.0, 40.0)
    depth = u(2.5, 4.0)
    x = -road.road_half + 0.5
    while x + 0.5 < road.road_half - 0.4:
        road.paint_rects.append([x, x + 0.5, zc, zc + depth, 0, 0, white])
        x += 1.0


# --- camera ----------------------------------------------------------------------------


def _sample_camera(
    rng: np.random.Generator, road: _Road, height: int, width: int
) -> tuple[Camera, int]:
    """A camera in one of the lanes, looking down the road; returns it and its lane."""
    u = rng.uniform
    n_lanes, centre_lane = road.n_lanes, road.centre_lane
    cam_lane = int(rng.integers(max(0, centre_lane - 1) if n_lanes > 2 else centre_lane, n_lanes))
    cam_x = road.lane_centre(cam_lane) + u(-0.4, 0.4)
    cam_h = u(1.5, 1.85)
    yaw = math.radians(u(-8.0, 8.0))
    pitch = math.radians(u(1.0, 7.0))  # looking down
    fov = math.radians(u(65.0, 85.0))
    forward = np.array(
        [math.sin(yaw) * math.cos(pitch), -math.sin(pitch), math.cos(yaw) * math.cos(pitch)]
    )
    right = np.array([math.cos(yaw), 0.0, -math.sin(yaw)])
    up = np.cross(forward, right)
    focal = width / (2 * math.tan(fov / 2))
    camera = Camera(
        np.array([cam_x, cam_h, 0.0]),
        forward,
        right,
        up,
        focal,
        width / 2,
        height / 2 + u(-0.05, 0.05) * height,
        height,
        width,
        yaw,
    )
    return camera, cam_lane


# --- primitives ------------------------------------------------------------------------


def _street_materials(rng: np.random.Generator, mats: Materials) -> _StreetMaterials:
    """Glass, roof, two foliage greens, bark and pole metal, shared by the scene's objects."""
    u = rng.uniform
    glass = mats.add(
        "glass", (u(0.03, 0.06), u(0.04, 0.07), u(0.05, 0.09)), rng.random(), 0.02, 1.0
    )
    roof = mats.add("roof", (u(0.1, 0.2),) * 3, rng.random(), 0.05, 1.0)
    foliage = [
        mats.add(
            "foliage",
            _hsv_color(rng, u(0.2, 0.33), u(0.55, 0.8), u(0.10, 0.22)),
            rng.random(),
            0.22,
            2.5,
        )
        for _ in range(2)
    ]
    trunk = mats.add(
        "trunk", _hsv_color(rng, u(0.05, 0.1), u(0.4, 0.6), u(0.08, 0.14)), rng.random(), 0.08, 3.0
    )
    pole = mats.add("pole", (u(0.2, 0.4),) * 3, rng.random(), 0.02, 1.0)
    return _StreetMaterials(glass, roof, foliage, trunk, pole)


def _sample_roadside(
    rng: np.random.Generator,
    mats: Materials,
    prims: _Primitives,
    road: _Road,
    street: _StreetMaterials,
    s: float,
) -> None:
    """One side of the street (``s`` = -1 left, +1 right): frontage, poles, trees, bushes."""
    _frontage(rng, mats, prims, road, street, s)
    _poles_and_signs(rng, mats, prims, road, street, s)
    _street_trees(rng, prims, road, street, s)
    _bushes(rng, prims, road, street, s)


def _frontage(
    rng: np.random.Generator,
    mats: Materials,
    prims: _Primitives,
    road: _Road,
    street: _StreetMaterials,
    s: float,
) -> None:
    """Buildings and open lots (trees, a hedge or a wall) along the building zone."""
    u = rng.uniform
    x_in = road.road_half + road.sidewalk  # inner edge of the building zone
    z = u(-25.0, -5.0)
    while z < 130.0:
        if rng.random() < 0.68:
            z = _building(rng, mats, prims, street, s, x_in, z)
        else:
            z = _open_lot(rng, mats, prims, street, s, x_in, z)


def _building(
    rng: np.random.Generator,
    mats: Materials,
    prims: _Primitives,
    street: _StreetMaterials,
    s: float,
    x_in: float,
    z: float,
) -> float:
    """A building box with a facade colour and windows; returns where the next lot starts."""
    u = rng.uniform
    length = u(8.0, 30.0)
    bh = u(4.0, 26.0)
    depth = u(8.0, 15.0)
    setback = u(0.0, 2.0) if rng.random() < 0.6 else 0.0
    hue, sat, val, kind = _WALL_PALETTE[int(rng.integers(len(_WALL_PALETTE)))]
    wall = mats.add(
        kind,
        _hsv_color(rng, hue + u(-0.02, 0.02), sat * u(0.8, 1.2), val * u(0.8, 1.2)),
        rng.random(),
        0.045,
        u(0.6, 1.4),
    )
    x0 = x_in + setback
    lo = [s * x0 if s > 0 else -(x0 + depth), 0.0, z]
    hi = [x0 + depth if s > 0 else -x0, bh, z + length]
    windows = (0, 0, 0, 0, 0)
    if rng.random() < 0.85:
        floor_h = u(2.8, 3.6)
        windows = (floor_h, floor_h * u(0.4, 0.6), u(0.8, 1.1), u(2.0, 3.5), u(0.9, 1.6))
    prims.add_box(lo, hi, wall, street.roof, street.glass, windows)
    return z + length + (u(0.0, 6.0) if rng.random() < 0.6 else 0.0)


def _open_lot(
    rng: np.random.Generator,
    mats: Materials,
    prims: _Primitives,
    street: _StreetMaterials,
    s: float,
    x_in: float,
    z: float,
) -> float:
    """An open lot: maybe a hedge or a low wall, and trees; returns where the next starts."""
    u = rng.uniform
    length = u(6.0, 22.0)
    if rng.random() < 0.35:
        hgt = u(0.8, 1.8)
        x0 = x_in + u(0.0, 1.0)
        lo = [x0 if s > 0 else -(x0 + 0.4), 0.0, z]
        hi = [x0 + 0.4 if s > 0 else -x0, hgt, z + length]
        if rng.random() < 0.5:
            hue, sat, val, kind = _WALL_PALETTE[int(rng.integers(len(_WALL_PALETTE)))]
            wm = mats.add(kind, _hsv_color(rng, hue, sat, val), rng.random(), 0.04, 1.0)
            prims.add_box(lo, hi, wm)
        else:
            prims.add_box(lo, hi, street.foliage[int(rng.integers(2))])
    zt = z + u(1.0, 4.0)
    while zt < z + length:
        x = s * (x_in + u(1.5, 5.0))
        prims.add_tree(rng, street, x, zt, u(0.8, 1.3))
        zt += u(4.0, 9.0)
    return z + length


def _poles_and_signs(
    rng: np.random.Generator,
    mats: Materials,
    prims: _Primitives,
    road: _Road,
    street: _StreetMaterials,
    s: float,
) -> None:
    """Poles (some street lamps with an arm over the road) and signs along the curb."""
    u = rng.uniform
    zp = u(0.0, 15.0)
    xp = s * (road.road_half + u(0.4, 0.8))
    while zp < 110.0:
        if rng.random() < 0.7:
            ph = u(5.0, 9.0)
            prims.cyls.append([xp, zp, u(0.07, 0.13), 0.0, ph, street.pole])
            if rng.random() < 0.6:  # lamp arm over the road
                arm = u(1.2, 2.5)
                xa0, xa1 = (xp - arm, xp) if s > 0 else (xp, xp + arm)
                prims.add_box([xa0, ph - 0.2, zp - 0.1], [xa1, ph, zp + 0.1], street.pole)
        else:  # a sign
            ph = u(2.2, 3.0)
            prims.cyls.append([xp, zp, 0.05, 0.0, ph, street.pole])
            sign = mats.add(
                "sign",
                _hsv_color(rng, rng.choice([0.0, 0.6, 0.12]), u(0.6, 0.9), u(0.3, 0.6)),
                rng.random(),
                0.0,
                1.0,
            )
            wdt = u(0.5, 0.8)
            prims.add_box([xp - wdt / 2, ph - wdt, zp - 0.06], [xp + wdt / 2, ph, zp - 0.02], sign)
        zp += u(12.0, 30.0)


def _street_trees(
    rng: np.random.Generator, prims: _Primitives, road: _Road, street: _StreetMaterials, s: float
) -> None:
    """A row of trees on the sidewalk, in some scenes."""
    u = rng.uniform
    if rng.random() >= 0.6:
        return
    zt = u(2.0, 12.0)
    xt = s * (road.road_half + road.sidewalk * u(0.55, 0.8))
    while zt < 90.0:
        prims.add_tree(rng, street, xt, zt, u(0.7, 1.1))
        zt += u(8.0, 16.0)


def _bushes(
    rng: np.random.Generator, prims: _Primitives, road: _Road, street: _StreetMaterials, s: float
) -> None:
    """Up to three bushes at the back of the sidewalk."""
    u = rng.uniform
    for _ in range(int(rng.integers(0, 4))):
        rb = u(0.5, 1.1)
        x = s * (road.road_half + road.sidewalk - rb * 0.5)
        zb = u(3.0, 60.0)
        rz = rb * u(1.0, 2.0)
        prims.ells.append([x, rb * 0.6, zb, rb, rb * 0.7, rz, street.foliage[int(rng.integers(2))]])


def _sample_cars(
    rng: np.random.Generator,
    mats: Materials,
    prims: _Primitives,
    road: _Road,
    street: _StreetMaterials,
    cam_lane: int,
) -> None:
    """Cars (body and glass cabin) and trucks in every lane, ahead of the camera."""
    u = rng.uniform
    for lane in range(road.n_lanes):
        xc = road.lane_centre(lane)
        zc = u(6.0, 14.0) if lane != cam_lane else u(9.0, 20.0)
        while zc < 70.0:
            if rng.random() >= 0.55:
                zc += u(6.0, 18.0)
                continue
            width_c, length_c = u(1.65, 1.95), u(3.8, 4.9)
            truck = rng.random() < 0.12
            body_h = u(2.2, 3.2) if truck else u(0.75, 1.0)
            hue, sat, val = _CAR_PALETTE[int(rng.integers(len(_CAR_PALETTE)))]
            paint = mats.add(
                "car",
                _hsv_color(rng, hue + u(-0.03, 0.03), sat, val * u(0.85, 1.15)),
                rng.random(),
                0.02,
                1.0,
            )
            x0 = xc + u(-0.3, 0.3) - width_c / 2
            prims.add_box([x0, 0.15, zc], [x0 + width_c, 0.15 + body_h, zc + length_c], paint)
            if not truck:
                cab_l = length_c * u(0.45, 0.6)
                cz0 = zc + length_c * u(0.2, 0.3)
                cab_h = u(0.45, 0.6)
                prims.add_box(
                    [x0 + 0.1, 0.15 + body_h, cz0],
                    [x0 + width_c - 0.1, 0.15 + body_h + cab_h, cz0 + cab_l],
                    street.glass,
                    paint,
                )
            zc += length_c + u(2.0, 8.0)


# --- light -----------------------------------------------------------------------------


def _sample_light(
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Sun direction, sky ambient, sun colour (ambient + sun <= 1 per channel), sky colours."""
    u = rng.uniform
    elev = math.radians(u(18.0, 65.0))
    azim = u(0.0, 2 * math.pi)
    sun = np.array(
        [math.cos(elev) * math.sin(azim), math.sin(elev), math.cos(elev) * math.cos(azim)]
    )
    a = u(0.14, 0.28)
    ambient = a * np.array([u(0.72, 0.82), u(0.86, 0.92), 1.0])
    s_int = u(0.62, 1.0 - a)
    sun_color = s_int * np.array([1.0, u(0.86, 0.94), u(0.70, 0.82)])
    sky_colors = np.array(
        [[u(0.5, 0.7), u(0.6, 0.75), u(0.75, 0.9)], [u(0.08, 0.2), u(0.2, 0.35), u(0.55, 0.8)]]
    )
    return sun, ambient, sun_color, sky_colors


def _assemble(
    camera: Camera,
    sun: np.ndarray,
    ambient: np.ndarray,
    sun_color: np.ndarray,
    sky_colors: np.ndarray,
    mats: Materials,
    road: _Road,
    prims: _Primitives,
) -> Scene:
    """The :class:`Scene` arrays from the builders' lists."""
    box_arr = np.asarray(prims.boxes, np.float64).reshape(-1, 14)
    cyl_arr = np.asarray(prims.cyls, np.float64).reshape(-1, 6)
    ell_arr = np.asarray(prims.ells, np.float64).reshape(-1, 7)
    return Scene(
        camera=camera,
        sun=sun,
        ambient=ambient,
        sun_color=sun_color,
        materials=mats,
        box_lo=box_arr[:, 0:3],
        box_hi=box_arr[:, 3:6],
        box_side=box_arr[:, 6].astype(np.int32),
        box_top=box_arr[:, 7].astype(np.int32),
        box_glass=box_arr[:, 8].astype(np.int32),
        box_windows=box_arr[:, 9:14],
        cyl=cyl_arr[:, :5],
        cyl_mat=cyl_arr[:, 5].astype(np.int32),
        ell=ell_arr[:, :6],
        ell_mat=ell_arr[:, 6].astype(np.int32),
        road_half=road.road_half,
        sidewalk=road.sidewalk,
        ground_mats=dict(road.ground_mats),
        paint_rects=np.asarray(road.paint_rects, np.float64).reshape(-1, 7),
        paint_tris=np.asarray(road.paint_tris, np.float64).reshape(-1, 7),
        sky_colors=sky_colors,
    )
