"""Vectorised numpy ray casting of a :class:`~liet.data.synthetic.scene.Scene`.

One primary ray per pixel finds the nearest surface (ground plane, boxes, vertical
cylinders, ellipsoids); each primitive is only tested on the pixels of its projected
bounding rectangle. Shadow rays from every surface point that faces the sun are tested
against the same primitives (culled in a sun-aligned 2-D frame), which gives hard cast
shadows. Light is linear throughout:

- ``albedo``: per-material colour x (1 + amplitude x world-anchored noise), in (0, 1);
- ``shade = ambient * (0.75 + 0.25 n_y) + sun * max(0, n . l) * visibility``, with
  ``ambient + sun <= 1`` per channel so shade stays in [0, 1]; the sky has albedo = its
  colour and shade = 1;
- ``image = albedo * shade``.

The LiDAR (:mod:`liet.data.synthetic.sensor`) scans the same surfaces: at each return
it reports, depending on its mode, the gray visible albedo (``ideal``), the material's
905 nm reflectance (``reflectivity``) or that reflectance with the range and incidence
falloff of a raw return (``intensity``) -- never the shade, so it holds no shadows.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from liet.data.synthetic.scene import Scene
from liet.data.synthetic.sensor import LidarConfig, SceneSurfaces, scan

__all__ = ["LidarConfig", "Render", "render_scene"]

_EPS = 1e-4
_DEFAULT_LIDAR = LidarConfig()
# the 12 edges of a box, as pairs of corner indices (corner k has bit 0 -> x, 1 -> y, 2 -> z)
_EDGES = np.array(
    [(0, 1), (2, 3), (4, 5), (6, 7), (0, 2), (1, 3), (4, 6), (5, 7), (0, 4), (1, 5), (2, 6), (3, 7)]
)
_CORNER_BITS = np.array([[(k >> a) & 1 for a in range(3)] for k in range(8)], dtype=np.float64)


@dataclass
class Render:
    """The rendered maps of one scene (H x W); colours are linear.

    Attributes:
        albedo, shade, image: (H, W, 3) float32 in [0, 1]; image = albedo * shade.
        shadow: (H, W) bool, cast shadow: the surface faces the sun but another object
            blocks it.
        lit: (H, W) bool, the surface faces the sun (n . l > 0.05) and sees it.
        sky: (H, W) bool.
        material: (H, W) int32 material index (0 = sky); material edges are where it changes.
        kind: (H, W) int16 material kind (:data:`~liet.data.synthetic.scene.KINDS`).
        depth: (H, W) float32 distance along the ray in metres (inf for the sky); the
            LiDAR sits at the camera centre, so this is also its range.
        cos_incidence: (H, W) float32 ``|cos|`` of the angle between the pixel's ray and
            the surface normal (0 for the sky).
        lidar: (H, W) float32 LiDAR values in [0, 1] (what they are depends on the mode
            of :class:`~liet.data.synthetic.sensor.LidarConfig`), 0 where ``lidar_mask``
            is False; None when rendered without LiDAR.
        lidar_mask: (H, W) bool, True where the LiDAR returned.
    """

    albedo: np.ndarray
    shade: np.ndarray
    image: np.ndarray
    shadow: np.ndarray
    lit: np.ndarray
    sky: np.ndarray
    material: np.ndarray
    kind: np.ndarray
    depth: np.ndarray
    cos_incidence: np.ndarray
    lidar: np.ndarray | None
    lidar_mask: np.ndarray | None


@functools.lru_cache(maxsize=1)
def _textures() -> np.ndarray:
    """Three tileable 256 x 256 noise textures in [-1, 1] (1/f spectrum), fixed for ever."""
    rng = np.random.default_rng(20240611)
    n = 256
    f = np.fft.fftfreq(n)
    rad = np.sqrt(f[:, None] ** 2 + f[None, :] ** 2)
    rad[0, 0] = 1.0
    spectrum = rad**-1.25 * (rad > 1.5 / n) * np.exp(-((rad / 0.25) ** 2))
    out = []
    for _ in range(3):
        noise = np.fft.ifft2(np.fft.fft2(rng.standard_normal((n, n))) * spectrum).real
        noise /= 2.5 * noise.std()
        out.append(np.clip(noise, -1.0, 1.0))
    return np.stack(out).astype(np.float32)


def _sample_texture(tex: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    iu = np.floor(u).astype(np.int64) & 255
    iv = np.floor(v).astype(np.int64) & 255
    return tex[iv, iu]


def _box_corners(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(N, 3), (N, 3) -> (N, 8, 3) corners."""
    return lo[:, None, :] + _CORNER_BITS[None] * (hi - lo)[:, None, :]


def _bounds(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned bounds of every primitive: boxes, then cylinders, then ellipsoids."""
    lo = [
        scene.box_lo,
        np.stack(
            [scene.cyl[:, 0] - scene.cyl[:, 2], scene.cyl[:, 3], scene.cyl[:, 1] - scene.cyl[:, 2]],
            1,
        ),
        scene.ell[:, :3] - scene.ell[:, 3:],
    ]
    hi = [
        scene.box_hi,
        np.stack(
            [scene.cyl[:, 0] + scene.cyl[:, 2], scene.cyl[:, 4], scene.cyl[:, 1] + scene.cyl[:, 2]],
            1,
        ),
        scene.ell[:, :3] + scene.ell[:, 3:],
    ]
    return np.concatenate(lo).reshape(-1, 3), np.concatenate(hi).reshape(-1, 3)


def _screen_rects(scene: Scene, lo: np.ndarray, hi: np.ndarray, near: float = 0.05) -> np.ndarray:
    """Pixel rectangles (N, 4) = r0, r1, c0, c1 (exclusive ends) covering each box."""
    cam = scene.camera
    n = len(lo)
    if n == 0:
        return np.zeros((0, 4), np.int64)
    rel = _box_corners(lo, hi) - cam.position
    xc, yc, zc = rel @ cam.right, rel @ cam.up, rel @ cam.forward  # (N, 8)
    # near-plane clipping: corners in front plus edge crossings of z = near
    za, zb = zc[:, _EDGES[:, 0]], zc[:, _EDGES[:, 1]]
    cross = (za - near) * (zb - near) < 0
    s = np.where(cross, (near - za) / np.where(cross, zb - za, 1.0), 0.0)
    ex = xc[:, _EDGES[:, 0]] + s * (xc[:, _EDGES[:, 1]] - xc[:, _EDGES[:, 0]])
    ey = yc[:, _EDGES[:, 0]] + s * (yc[:, _EDGES[:, 1]] - yc[:, _EDGES[:, 0]])
    px = np.concatenate([xc, ex], 1)
    py = np.concatenate([yc, ey], 1)
    pz = np.concatenate([zc, np.full_like(ex, near)], 1)
    valid = np.concatenate([zc >= near, cross], 1)
    pz = np.where(valid, pz, 1.0)
    u = cam.cx + cam.focal * px / pz
    v = cam.cy - cam.focal * py / pz
    big = 1e9
    umin = np.where(valid, u, big).min(1)
    umax = np.where(valid, u, -big).max(1)
    vmin = np.where(valid, v, big).min(1)
    vmax = np.where(valid, v, -big).max(1)
    rects = np.stack(
        [np.floor(vmin) - 1, np.ceil(vmax) + 1, np.floor(umin) - 1, np.ceil(umax) + 1], 1
    )
    rects[:, 0:2] = np.clip(rects[:, 0:2], 0, cam.height)
    rects[:, 2:4] = np.clip(rects[:, 2:4], 0, cam.width)
    rects = np.where(np.isfinite(rects), rects, 0).astype(np.int64)
    return rects


def _ground_material(scene: Scene, x: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Material index of the ground at world (x, z)."""
    gm = scene.ground_mats
    ax = np.abs(x)
    rh, sw = scene.road_half, scene.sidewalk
    mat = np.full(x.shape, gm["asphalt"], np.int32)
    mat[ax > rh] = gm["sidewalk"]
    mat[(ax > rh) & (ax < rh + 0.25)] = gm["curb"]
    outer = ax > rh + sw
    mat[outer & (x < 0)] = gm["verge_left"]
    mat[outer & (x >= 0)] = gm["verge_right"]
    road = np.flatnonzero(ax <= rh)
    xr, zr = x[road], z[road]
    mr = mat[road]
    for x0, x1, z0, z1, period, dash, m in scene.paint_rects.tolist():
        sel = (xr >= x0) & (xr <= x1) & (zr >= z0) & (zr <= z1)
        if period > 0:
            sel &= np.mod(zr - z0, period) < dash
        mr[sel] = int(m)
    for ax0, az0, ax1, az1, ax2, az2, m in scene.paint_tris.tolist():
        box = (
            (xr >= min(ax0, ax1, ax2))
            & (xr <= max(ax0, ax1, ax2))
            & (zr >= min(az0, az1, az2))
            & (zr <= max(az0, az1, az2))
        )
        bi = np.flatnonzero(box)
        if bi.size == 0:
            continue
        xb, zb = xr[bi], zr[bi]
        d0 = (ax1 - ax0) * (zb - az0) - (az1 - az0) * (xb - ax0)
        d1 = (ax2 - ax1) * (zb - az1) - (az2 - az1) * (xb - ax1)
        d2 = (ax0 - ax2) * (zb - az2) - (az0 - az2) * (xb - ax2)
        inside = ((d0 >= 0) & (d1 >= 0) & (d2 >= 0)) | ((d0 <= 0) & (d1 <= 0) & (d2 <= 0))
        mr[bi[inside]] = int(m)
    mat[road] = mr
    return mat


def _sun_occluded(scene: Scene, pts: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(N, 3) points -> (N,) bool: a primitive blocks the ray towards the sun."""
    n_pts = len(pts)
    occ = np.zeros(n_pts, bool)
    if n_pts == 0 or len(lo) == 0:
        return occ
    sun = scene.sun.astype(np.float64)
    e1 = np.cross(sun, [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1) + 1e-12
    e2 = np.cross(sun, e1)
    p1 = pts @ e1.astype(np.float32)
    p2 = pts @ e2.astype(np.float32)
    ps = pts @ sun.astype(np.float32)
    order = np.argsort(p1)
    p1s = p1[order]
    corners = _box_corners(lo, hi)
    c1, c2, cs = corners @ e1, corners @ e2, corners @ sun
    b_lo1, b_hi1 = c1.min(1), c1.max(1)
    b_lo2, b_hi2 = c2.min(1).tolist(), c2.max(1).tolist()
    b_his = cs.max(1).tolist()
    lo_l, hi_l = lo.tolist(), hi.tolist()
    cyl_l, ell_l = scene.cyl.tolist(), scene.ell.tolist()
    i0s = np.searchsorted(p1s, b_lo1, "left")
    i1s = np.searchsorted(p1s, b_hi1, "right")
    lx, ly, lz = (float(c) for c in sun)
    inv = [1.0 / c if abs(c) > 1e-9 else 1e12 for c in (lx, ly, lz)]
    nb, nc = len(scene.box_lo), len(scene.cyl)
    for k in range(len(lo)):
        i0, i1 = i0s[k], i1s[k]
        if i1 <= i0:
            continue
        idx = order[i0:i1]
        sel = (p2[idx] >= b_lo2[k]) & (p2[idx] <= b_hi2[k]) & (ps[idx] < b_his[k])
        idx = idx[sel]
        if idx.size == 0:
            continue
        idx = idx[~occ[idx]]
        if idx.size == 0:
            continue
        o = pts[idx]
        ox, oy, oz = o[:, 0], o[:, 1], o[:, 2]
        if k < nb:
            # the direction is constant: the entry plane of each slab is known from its sign
            tn = tf = None
            for a, o_a in enumerate((ox, oy, oz)):
                near_p, far_p = (lo_l[k][a], hi_l[k][a]) if inv[a] > 0 else (hi_l[k][a], lo_l[k][a])
                enter, leave = (near_p - o_a) * inv[a], (far_p - o_a) * inv[a]
                tn = enter if tn is None else np.maximum(tn, enter)
                tf = leave if tf is None else np.minimum(tf, leave)
            hit = (tf >= tn) & (tf > _EPS)
        elif k < nb + nc:
            cx, cz, r, y0, y1 = cyl_l[k - nb]
            px, pz = ox - cx, oz - cz
            a = lx * lx + lz * lz
            b = px * lx + pz * lz
            c = px * px + pz * pz - r * r
            disc = b * b - a * c
            sq = np.sqrt(np.maximum(disc, 0.0))
            ta, tb = (-b - sq) / a, (-b + sq) / a
            ty0, ty1 = (y0 - oy) * inv[1], (y1 - oy) * inv[1]
            hit = (disc >= 0) & (np.minimum(tb, ty1) >= np.maximum(np.maximum(ta, ty0), _EPS))
        else:
            cx, cy, cz, rx, ry, rz = ell_l[k - nb - nc]
            qx, qy, qz = (ox - cx) / rx, (oy - cy) / ry, (oz - cz) / rz
            dx, dy, dz = lx / rx, ly / ry, lz / rz
            a = dx * dx + dy * dy + dz * dz
            b = qx * dx + qy * dy + qz * dz
            c = qx * qx + qy * qy + qz * qz - 1.0
            disc = b * b - a * c
            hit = (disc >= 0) & ((-b + np.sqrt(np.maximum(disc, 0.0))) / a > _EPS)
        occ[idx[hit]] = True
    return occ


def render_scene(
    scene: Scene,
    rng: np.random.Generator,
    *,
    shadows: bool = True,
    lidar: LidarConfig | None = _DEFAULT_LIDAR,
) -> Render:
    """Ray-cast ``scene``; see the module docstring for the light and LiDAR models.

    Args:
        scene: the scene (its camera fixes H and W).
        rng: random numbers for the LiDAR noise and scan jitter (the draws do not depend
            on the LiDAR mode).
        shadows: cast shadow rays (False gives shade without cast shadows, faster).
        lidar: scan pattern and sensor mode, or None to skip the LiDAR.
    """
    cam = scene.camera
    H, W = cam.height, cam.width
    rays = _primary_rays(scene)
    lo, hi = _bounds(scene)
    t_buf, hit_kind, prim = _intersect(scene, rays, lo, hi)
    surf = _surface(scene, rays, t_buf, hit_kind, prim)
    mtab = scene.materials.arrays()
    tex = _textures()
    albedo, (tu, tv) = _albedo(scene, surf, rays, mtab, tex)
    shade, shadow, lit = _shade(scene, surf, lo, hi, shadows)
    image = albedo * shade
    material = surf.mat.reshape(H, W)
    sky = surf.sky.reshape(H, W)

    dirs = (rays.dx.ravel(), rays.dy.ravel(), rays.dz.ravel())
    cos_inc = np.abs(sum(n * d for n, d in zip(surf.normal, dirs))).reshape(H, W)
    cos_inc[sky] = 0.0
    lid = lid_mask = None
    if lidar is not None:
        maps = SceneSurfaces(
            surface=~sky,
            depth=t_buf,
            material=material,
            cos_incidence=cos_inc,
            gray_albedo=albedo.mean(1).reshape(H, W),
            nir_texture=_sample_texture(tex[2], tu * 9.0, tv * 9.0).reshape(H, W),
        )
        lid, lid_mask = scan(scene, rng, lidar, maps, mtab)
    return Render(
        albedo.reshape(H, W, 3),
        shade.reshape(H, W, 3),
        image.reshape(H, W, 3),
        shadow.reshape(H, W),
        lit.reshape(H, W),
        sky,
        material,
        mtab["kind"][material],
        t_buf,
        cos_inc.astype(np.float32),
        lid,
        lid_mask,
    )


# --- primary rays and the nearest hit ---------------------------------------------------


@dataclass
class _Rays:
    """One primary ray per pixel: unit directions (H, W) float32 per axis, their inverses
    (tiny components replaced by 1e-9) and the camera origin."""

    dx: np.ndarray
    dy: np.ndarray
    dz: np.ndarray
    inv: list[np.ndarray]
    origin: tuple[float, float, float]


def _primary_rays(scene: Scene) -> _Rays:
    cam = scene.camera
    f32 = np.float32
    fwd, rgt, up = (v.astype(f32) for v in (cam.forward, cam.right, cam.up))
    jj = ((np.arange(cam.width, dtype=f32) + f32(0.5) - f32(cam.cx)) / f32(cam.focal))[None, :]
    ii = ((np.arange(cam.height, dtype=f32) + f32(0.5) - f32(cam.cy)) / f32(cam.focal))[:, None]
    dx = fwd[0] + jj * rgt[0] - ii * up[0]
    dy = fwd[1] + jj * rgt[1] - ii * up[1]
    dz = fwd[2] + jj * rgt[2] - ii * up[2]
    norm = 1.0 / np.sqrt(dx * dx + dy * dy + dz * dz)
    dx, dy, dz = dx * norm, dy * norm, dz * norm
    tiny = f32(1e-9)
    inv = [1.0 / np.where(np.abs(d) < tiny, tiny, d) for d in (dx, dy, dz)]
    ox, oy, oz = (float(c) for c in cam.position)
    return _Rays(dx, dy, dz, inv, (ox, oy, oz))


# hit codes of the primary rays
_SKY, _GROUND, _BOX, _CYLINDER, _ELLIPSOID = 0, 1, 2, 3, 4


def _intersect(
    scene: Scene, rays: _Rays, lo: np.ndarray, hi: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nearest hit per pixel: distance (H, W) float32 (inf for the sky), hit code (H, W)
    int8 (``_SKY`` ... ``_ELLIPSOID``) and primitive index (H, W) int32 (-1 for none).

    Each primitive is tested only on the pixels of its projected bounding rectangle,
    front to back, so that hidden primitives are skipped by the depth test.
    """
    cam = scene.camera
    H, W = cam.height, cam.width
    f32 = np.float32
    t_buf = np.full((H, W), np.inf, f32)
    code_buf = np.zeros((H, W), np.int8)
    prim = np.full((H, W), -1, np.int32)

    ground = rays.dy < -1e-6
    t_buf[ground] = (-rays.origin[1] / rays.dy[ground]).astype(f32)
    code_buf[ground] = _GROUND

    rects = _screen_rects(scene, lo, hi)
    nb, nc = len(scene.box_lo), len(scene.cyl)
    origin = cam.position.astype(np.float64)
    lo_l, hi_l = lo.tolist(), hi.tolist()
    cyl_l, ell_l = scene.cyl.tolist(), scene.ell.tolist()
    near_dist = np.linalg.norm(np.maximum(np.maximum(lo - origin, origin - hi), 0.0), axis=1)
    for k in np.argsort(near_dist, kind="stable"):
        r0, r1, c0, c1 = (int(v) for v in rects[k])
        if r1 <= r0 or c1 <= c0:
            continue
        win = (slice(r0, r1), slice(c0, c1))
        tb = t_buf[win]
        if near_dist[k] >= float(tb.max()):
            continue
        if k < nb:
            found = _hit_box(lo_l[k], hi_l[k], rays, win, tb)
            code = _BOX
        elif k < nb + nc:
            found = _hit_cylinder(cyl_l[k - nb], rays, win, tb)
            code = _CYLINDER
        else:
            found = _hit_ellipsoid(ell_l[k - nb - nc], rays, win, tb)
            code = _ELLIPSOID
        if found is None:
            continue
        t, hit = found
        tb[hit] = t[hit]
        code_buf[win][hit] = code
        prim[win][hit] = k
    return t_buf, code_buf, prim


def _hit_box(
    lo: list[float], hi: list[float], rays: _Rays, win: tuple[slice, slice], tb: np.ndarray
) -> tuple[np.ndarray, np.ndarray] | None:
    """Slab test of one box on the window ``win``: (entry distance, hit nearer than ``tb``),
    or None where nothing is hit (or the camera is inside the box: not supported)."""
    tn = tf = None
    for a, o_a in enumerate(rays.origin):
        l_a, h_a = lo[a], hi[a]
        inv_a = rays.inv[a][win]
        if o_a < l_a:
            enter, leave = (l_a - o_a) * inv_a, (h_a - o_a) * inv_a
        elif o_a > h_a:
            enter, leave = (h_a - o_a) * inv_a, (l_a - o_a) * inv_a
        else:  # the camera lies between the two planes of this axis
            enter = None
            leave = np.maximum((l_a - o_a) * inv_a, (h_a - o_a) * inv_a)
        if enter is not None:
            tn = enter if tn is None else np.maximum(tn, enter)
        tf = leave if tf is None else np.minimum(tf, leave)
    if tn is None:
        return None
    hit = (tf >= tn) & (tn > _EPS) & (tn < tb)
    return (tn, hit) if hit.any() else None


def _hit_cylinder(
    cyl: list[float], rays: _Rays, win: tuple[slice, slice], tb: np.ndarray
) -> tuple[np.ndarray, np.ndarray] | None:
    """One vertical cylinder (cx, cz, r, y0, y1), its side only; as :func:`_hit_box`."""
    ox, oy, oz = rays.origin
    cx, cz, r, y0, y1 = cyl
    px, pz = ox - cx, oz - cz
    ddx, ddy, ddz = rays.dx[win], rays.dy[win], rays.dz[win]
    a = ddx * ddx + ddz * ddz
    b = px * ddx + pz * ddz
    c = px * px + pz * pz - r * r
    disc = b * b - a * c
    t = (-b - np.sqrt(np.maximum(disc, 0.0))) / np.maximum(a, 1e-12)
    y = oy + t * ddy
    hit = (disc >= 0) & (t > _EPS) & (t < tb) & (y >= y0) & (y <= y1)
    return (t, hit) if hit.any() else None


def _hit_ellipsoid(
    ell: list[float], rays: _Rays, win: tuple[slice, slice], tb: np.ndarray
) -> tuple[np.ndarray, np.ndarray] | None:
    """One axis-aligned ellipsoid (cx, cy, cz, rx, ry, rz); as :func:`_hit_box`."""
    ox, oy, oz = rays.origin
    cx, cy, cz, rx, ry, rz = ell
    qx, qy, qz = (ox - cx) / rx, (oy - cy) / ry, (oz - cz) / rz
    ddx, ddy, ddz = rays.dx[win] / rx, rays.dy[win] / ry, rays.dz[win] / rz
    a = ddx * ddx + ddy * ddy + ddz * ddz
    b = qx * ddx + qy * ddy + qz * ddz
    c = qx * qx + qy * qy + qz * qz - 1.0
    disc = b * b - a * c
    t = (-b - np.sqrt(np.maximum(disc, 0.0))) / a
    hit = (disc >= 0) & (t > _EPS) & (t < tb)
    return (t, hit) if hit.any() else None


# --- surface points: position, normal, material -----------------------------------------


_Vec3 = tuple[np.ndarray, np.ndarray, np.ndarray]  # per-axis (N,) arrays


@dataclass
class _Surface:
    """The surface seen by each pixel, flattened to N = H * W entries.

    Attributes:
        sky: (N,) bool.
        t: (N,) float32 hit distance (0 for the sky).
        pos: (px, py, pz), each (N,) float32 world position.
        normal: (nx, ny, nz), each (N,) float32 unit normal (+Y for the sky).
        mat: (N,) int32 material index (0 for the sky).
    """

    sky: np.ndarray
    t: np.ndarray
    pos: tuple[np.ndarray, np.ndarray, np.ndarray]
    normal: tuple[np.ndarray, np.ndarray, np.ndarray]
    mat: np.ndarray


def _surface(
    scene: Scene, rays: _Rays, t_buf: np.ndarray, hit_kind: np.ndarray, prim: np.ndarray
) -> _Surface:
    f32 = np.float32
    n_pix = t_buf.size
    ox, oy, oz = rays.origin
    sky = (hit_kind == _SKY).ravel()
    t_f = np.where(sky, f32(0.0), t_buf.ravel())
    dxf, dyf, dzf = rays.dx.ravel(), rays.dy.ravel(), rays.dz.ravel()
    pos = (ox + t_f * dxf, oy + t_f * dyf, oz + t_f * dzf)
    kind_f, prim_f = hit_kind.ravel(), prim.ravel()
    normal = (np.zeros(n_pix, f32), np.ones(n_pix, f32), np.zeros(n_pix, f32))
    mat = np.zeros(n_pix, np.int32)
    gi = np.flatnonzero(kind_f == _GROUND)
    mat[gi] = _ground_material(scene, pos[0][gi], pos[2][gi])
    _box_surfaces(scene, np.flatnonzero(kind_f == _BOX), prim_f, pos, (dxf, dyf, dzf), normal, mat)
    _cylinder_surfaces(scene, np.flatnonzero(kind_f == _CYLINDER), prim_f, pos, normal, mat)
    _ellipsoid_surfaces(scene, np.flatnonzero(kind_f == _ELLIPSOID), prim_f, pos, normal, mat)
    return _Surface(sky, t_f, pos, normal, mat)


def _box_surfaces(
    scene: Scene,
    pix: np.ndarray,
    prim_f: np.ndarray,
    pos: _Vec3,
    dirs: _Vec3,
    normal: _Vec3,
    mat: np.ndarray,
) -> None:
    """Normals and materials (side, top or window glass) of the box pixels ``pix``."""
    if not pix.size:
        return
    f32 = np.float32
    px_, py_, pz_ = pos
    nx, ny, nz = normal
    bi = prim_f[pix]
    # the face hit: the axis along which the point is closest to one of the box's planes
    p = np.stack([px_[pix], py_[pix], pz_[pix]], 1)
    lo_b, hi_b = scene.box_lo.astype(f32)[bi], scene.box_hi.astype(f32)[bi]
    gap = np.minimum(np.abs(p - lo_b), np.abs(p - hi_b))
    ax = np.argmin(gap, axis=1)
    dsel = np.stack([d[pix] for d in dirs], 1)
    sign = -np.sign(dsel[np.arange(bi.size), ax]).astype(f32)
    nx[pix] = np.where(ax == 0, sign, f32(0.0))
    ny[pix] = np.where(ax == 1, sign, f32(0.0))
    nz[pix] = np.where(ax == 2, sign, f32(0.0))
    top = (ax == 1) & (sign > 0)
    m = np.where(top, scene.box_top[bi], scene.box_side[bi])
    glass = scene.box_glass[bi]
    win_p = scene.box_windows.astype(f32)[bi]
    has_win = (glass >= 0) & (win_p[:, 0] > 0) & (ax != 1)
    if has_win.any():
        bx, by, bz = px_[pix], py_[pix], pz_[pix]
        along = np.where(ax == 0, bz - lo_b[:, 2], bx - lo_b[:, 0])
        face_len = np.where(ax == 0, hi_b[:, 2] - lo_b[:, 2], hi_b[:, 0] - lo_b[:, 0])
        floor_h, win_h, sill, spacing, win_w = (win_p[:, i] for i in range(5))
        safe_fh = np.where(floor_h > 0, floor_h, 1.0)
        safe_sp = np.where(spacing > 0, spacing, 1.0)
        yy = np.mod(by, safe_fh)
        hh = np.mod(along, safe_sp)
        is_win = (
            has_win
            & (yy >= sill)
            & (yy <= sill + win_h)
            & (np.abs(hh - safe_sp / 2) <= win_w / 2)
            & (along > 0.6)
            & (along < face_len - 0.6)
            & (by < hi_b[:, 1] - 0.6)
        )
        m = np.where(is_win, glass, m)
    mat[pix] = m


def _cylinder_surfaces(
    scene: Scene, pix: np.ndarray, prim_f: np.ndarray, pos: _Vec3, normal: _Vec3, mat: np.ndarray
) -> None:
    """Horizontal normals and materials of the cylinder pixels ``pix``."""
    if not pix.size:
        return
    nx, ny, nz = normal
    ci = prim_f[pix] - len(scene.box_lo)
    cyl = scene.cyl.astype(np.float32)[ci]
    cnx, cnz = pos[0][pix] - cyl[:, 0], pos[2][pix] - cyl[:, 1]
    nn = 1.0 / (np.sqrt(cnx * cnx + cnz * cnz) + 1e-9)
    nx[pix], ny[pix], nz[pix] = cnx * nn, 0.0, cnz * nn
    mat[pix] = scene.cyl_mat[ci]


def _ellipsoid_surfaces(
    scene: Scene, pix: np.ndarray, prim_f: np.ndarray, pos: _Vec3, normal: _Vec3, mat: np.ndarray
) -> None:
    """Gradient normals and materials of the ellipsoid pixels ``pix``."""
    if not pix.size:
        return
    nx, ny, nz = normal
    ei = prim_f[pix] - len(scene.box_lo) - len(scene.cyl)
    ell = scene.ell.astype(np.float32)[ei]
    gx = (pos[0][pix] - ell[:, 0]) / ell[:, 3] ** 2
    gy = (pos[1][pix] - ell[:, 1]) / ell[:, 4] ** 2
    gz = (pos[2][pix] - ell[:, 2]) / ell[:, 5] ** 2
    nn = 1.0 / (np.sqrt(gx * gx + gy * gy + gz * gz) + 1e-12)
    nx[pix], ny[pix], nz[pix] = gx * nn, gy * nn, gz * nn
    mat[pix] = scene.ell_mat[ei]


# --- albedo and shade -------------------------------------------------------------------


def _albedo(
    scene: Scene, surf: _Surface, rays: _Rays, mtab: dict[str, np.ndarray], tex: np.ndarray
) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]:
    """(N, 3) linear albedo (material colour x world-anchored texture; the sky's gradient)
    and the (u, v) texture coordinates (N,) of every pixel (world metres)."""
    f32 = np.float32
    px_, py_, pz_ = surf.pos
    nx, ny, nz = surf.normal
    mat_f, sky = surf.mat, surf.sky
    anx, any_, anz = np.abs(nx), np.abs(ny), np.abs(nz)
    horiz = any_ >= np.maximum(anx, anz)
    tu = np.where(horiz | (anx < anz), px_, pz_)
    tv = np.where(horiz, pz_, py_)
    freq = mtab["tex_freq"][mat_f] * f32(16.0)
    offs = (mat_f * 37).astype(f32)
    uu, vv = tu * freq + offs, tv * freq + offs
    noise = 0.65 * _sample_texture(tex[0], uu, vv) + 0.35 * _sample_texture(
        tex[1], uu * 3.1, vv * 3.1
    )
    albedo = mtab["albedo"][mat_f] * (1.0 + mtab["tex_amp"][mat_f] * noise)[:, None]
    np.clip(albedo, 0.005, 0.95, out=albedo)
    elev = np.clip(rays.dy.ravel()[sky], 0.0, 1.0) ** 0.6
    hz, zn = scene.sky_colors.astype(f32)
    albedo[sky] = hz[None, :] + (zn - hz)[None, :] * elev[:, None]
    return albedo, (tu, tv)


def _shade(
    scene: Scene, surf: _Surface, lo: np.ndarray, hi: np.ndarray, shadows: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(N, 3) shade = ambient sky term + sun x visibility, and the (N,) cast-shadow and
    lit masks; the sky has shade 1."""
    f32 = np.float32
    px_, py_, pz_ = surf.pos
    nx, ny, nz = surf.normal
    sky, t_f = surf.sky, surf.t
    sun = scene.sun.astype(f32)
    ndl = nx * sun[0] + ny * sun[1] + nz * sun[2]
    facing = (ndl > 0) & ~sky
    vis = facing.copy()
    if shadows:
        fi = np.flatnonzero(facing)
        eps = 0.02 + 0.002 * t_f[fi]
        pts = np.stack([px_[fi] + nx[fi] * eps, py_[fi] + ny[fi] * eps, pz_[fi] + nz[fi] * eps], 1)
        vis[fi] = ~_sun_occluded(scene, pts, lo, hi)
    direct = np.maximum(ndl, f32(0.0)) * vis
    amb_f = 0.75 + 0.25 * ny
    amb, sun_c = scene.ambient.astype(f32), scene.sun_color.astype(f32)
    shade = amb[None, :] * amb_f[:, None] + sun_c[None, :] * direct[:, None]
    np.clip(shade, 0.0, 1.0, out=shade)
    shade[sky] = 1.0
    shadow = facing & ~vis & (ndl > 0.05)
    lit = vis & (ndl > 0.05)
    return shade, shadow, lit
