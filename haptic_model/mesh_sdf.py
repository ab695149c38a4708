"""Signed distance of a watertight triangle mesh, sampled once on a grid (surface kind "mesh").

Build time (:func:`build_sdf_grid`, numpy/scipy/trimesh): the signed distance of the mesh is
sampled on a regular grid covering its bounds plus a padding (phi > 0 outside, < 0 inside, the
convention of :mod:`haptic_model.surfaces`), then turned by :func:`spline_coefficients` into
the coefficients of the interpolating tricubic B-spline with natural end conditions. The spline
is C2: phi, its gradient and its Hessian are continuous, it passes through the samples, and it
reproduces linear fields exactly.

Run time (:func:`mesh_sdf_eval`, compiled): the spline and its analytic first and second
derivatives at one point, 64 coefficients, no allocation. Outside the sampled box the point
is clamped to the box and the distance to the box is added (phi stays positive and grows
outwards with unit slope).

Layout in ``sp`` (from index SP_MESH = 10): origin (3) [m] = position of sample (0, 0, 0),
spacing (1) [m], sample grid shape (3) [-]. The ``grid`` argument of the kernel is the
coefficient array of :func:`spline_coefficients`, shape (n0 + 2, n1 + 2, n2 + 2): one ghost
layer on each side, coefficient [i + 1, j + 1, k + 1] belongs to sample (i, j, k).
"""

from __future__ import annotations

import hashlib
import math
import os
from pathlib import Path

import numpy as np

from .jit import njit

try:  # the one-off grid builder is compiled whenever numba is there (HAPTIC_LAB_NO_JIT only
    # switches the run-time kernels to plain Python; building in plain Python takes minutes)
    import numba as _numba

    _build_jit = _numba.njit(cache=True, nogil=True)
except ImportError:  # pragma: no cover
    def _build_jit(fn):
        return fn

SP_MESH = 10

SDF_VERSION = 1  # bump when the sampling changes, to invalidate the on-disk cache
_MEMO: dict[str, tuple[np.ndarray, float, np.ndarray]] = {}
_MEMO_MAX = 16


# ----------------------------------------------------------------------------- kernel


@njit
def _bspline3(t):
    """Uniform cubic B-spline weights of the 4 coefficients around a cell, t in [0, 1]:
    values, first and second derivatives (per unit of the grid index)."""
    s = 1.0 - t
    t2 = t * t
    t3 = t2 * t
    w = (s * s * s / 6.0, (3.0 * t3 - 6.0 * t2 + 4.0) / 6.0,
         (-3.0 * t3 + 3.0 * t2 + 3.0 * t + 1.0) / 6.0, t3 / 6.0)
    d = (-0.5 * s * s, 1.5 * t2 - 2.0 * t, -1.5 * t2 + t + 0.5, 0.5 * t2)
    e = (s, 3.0 * t - 2.0, 1.0 - 3.0 * t, t)
    return w, d, e


@njit
def _cell(u, n, o, h, x):
    """Grid coordinate u of x clamped to [0, n - 1]: (cell index, local t in [0, 1], offset
    of x from the box along this axis: 0 inside, else x minus the nearest box face)."""
    if u <= 0.0:
        return 0, 0.0, min(x - o, 0.0)
    if u >= n - 1.0:
        return n - 2, 1.0, max(x - (o + (n - 1) * h), 0.0)
    i = int(math.floor(u))
    if i > n - 2:
        i = n - 2
    return i, u - i, 0.0


@njit
def mesh_sdf_eval(sp, grid, x, y, z):
    """phi, grad phi and Hessian (xx, xy, xz, yy, yz, zz) of the tricubic B-spline SDF."""
    o0, o1, o2, h = sp[SP_MESH], sp[SP_MESH + 1], sp[SP_MESH + 2], sp[SP_MESH + 3]
    inv = 1.0 / h
    n0, n1, n2 = grid.shape[0] - 2, grid.shape[1] - 2, grid.shape[2] - 2
    i, tu, rx = _cell((x - o0) * inv, n0, o0, h, x)
    j, tv, ry = _cell((y - o1) * inv, n1, o1, h, y)
    k, tw, rz = _cell((z - o2) * inv, n2, o2, h, z)
    wx, dx, ex = _bspline3(tu)
    wy, dy, ey = _bspline3(tv)
    wz, dz, ez = _bspline3(tw)
    wz0, wz1, wz2, wz3 = wz
    dz0, dz1, dz2, dz3 = dz
    ez0, ez1, ez2, ez3 = ez
    f = 0.0
    fx = fy = fz = 0.0
    fxx = fxy = fxz = fyy = fyz = fzz = 0.0
    for a in range(4):
        # contract z then y for this x-slab: p<y-order><z-order>
        p00 = p10 = p20 = p01 = p11 = p02 = 0.0
        for b in range(4):
            c0 = grid[i + a, j + b, k]
            c1 = grid[i + a, j + b, k + 1]
            c2 = grid[i + a, j + b, k + 2]
            c3 = grid[i + a, j + b, k + 3]
            s0 = wz0 * c0 + wz1 * c1 + wz2 * c2 + wz3 * c3
            s1 = dz0 * c0 + dz1 * c1 + dz2 * c2 + dz3 * c3
            s2 = ez0 * c0 + ez1 * c1 + ez2 * c2 + ez3 * c3
            vb, db, eb = wy[b], dy[b], ey[b]
            p00 += vb * s0
            p10 += db * s0
            p20 += eb * s0
            p01 += vb * s1
            p11 += db * s1
            p02 += vb * s2
        va, da, ea = wx[a], dx[a], ex[a]
        f += va * p00
        fx += da * p00
        fxx += ea * p00
        fy += va * p10
        fxy += da * p10
        fyy += va * p20
        fz += va * p01
        fxz += da * p01
        fyz += va * p11
        fzz += va * p02
    fx *= inv
    fy *= inv
    fz *= inv
    i2 = inv * inv
    fxx *= i2
    fxy *= i2
    fxz *= i2
    fyy *= i2
    fyz *= i2
    fzz *= i2
    # outside the box: phi(clamp(p)) + |p - clamp(p)|
    if rx != 0.0 or ry != 0.0 or rz != 0.0:
        d = math.sqrt(rx * rx + ry * ry + rz * rz)
        f += d
        ux, uy, uz = rx / d, ry / d, rz / d
        id_ = 1.0 / d
        # clamped axes: the spline no longer depends on them; the distance term takes over
        if rx != 0.0:
            fx, fxx, fxy, fxz = ux, (1.0 - ux * ux) * id_, 0.0, 0.0
        if ry != 0.0:
            fy, fyy, fxy, fyz = uy, (1.0 - uy * uy) * id_, 0.0, 0.0
        if rz != 0.0:
            fz, fzz, fxz, fyz = uz, (1.0 - uz * uz) * id_, 0.0, 0.0
        if rx != 0.0 and ry != 0.0:
            fxy = -ux * uy * id_
        if rx != 0.0 and rz != 0.0:
            fxz = -ux * uz * id_
        if ry != 0.0 and rz != 0.0:
            fyz = -uy * uz * id_
    return f, fx, fy, fz, fxx, fxy, fxz, fyy, fyz, fzz


def pack_mesh_sdf(sp: np.ndarray, origin, spacing: float, coeffs: np.ndarray) -> None:
    """Write the grid description into ``sp`` (in place) for :func:`mesh_sdf_eval`."""
    sp[SP_MESH:SP_MESH + 3] = origin
    sp[SP_MESH + 3] = spacing
    sp[SP_MESH + 4:SP_MESH + 7] = np.asarray(coeffs.shape) - 2


# ----------------------------------------------------------------------------- spline


def _natural_spline_axis(f: np.ndarray, axis: int) -> np.ndarray:
    """B-spline coefficients along ``axis`` of the natural cubic spline through ``f``,
    with one ghost coefficient appended on each side (c[-1] = 2 c[0] - c[1], ...)."""
    from scipy.linalg import solve_banded

    f = np.moveaxis(f, axis, 0)
    n = f.shape[0]
    ab = np.zeros((3, n))
    ab[1, :] = 4.0 / 6.0
    ab[0, 1:] = 1.0 / 6.0
    ab[2, :-1] = 1.0 / 6.0
    # natural end conditions: f''(ends) = 0  <=>  c[0] = f[0], c[n-1] = f[n-1]
    ab[1, 0] = ab[1, -1] = 1.0
    ab[0, 1] = 0.0
    ab[2, -2] = 0.0
    c = solve_banded((1, 1), ab, f.reshape(n, -1)).reshape(f.shape)
    out = np.empty((n + 2,) + f.shape[1:])
    out[1:-1] = c
    out[0] = 2.0 * c[0] - c[1]
    out[-1] = 2.0 * c[-1] - c[-2]
    return np.moveaxis(out, 0, axis)


def spline_coefficients(samples: np.ndarray) -> np.ndarray:
    """Kernel ``grid`` for sampled values (n0, n1, n2), each n >= 3: the tricubic natural
    B-spline coefficients with one ghost layer, shape (n0 + 2, n1 + 2, n2 + 2)."""
    c = np.asarray(samples, dtype=float)
    if c.ndim != 3 or min(c.shape) < 3:
        raise ValueError(
            f"samples of shape {c.shape} are not allowed: a 3-D grid with >= 3 points per axis")
    for axis in range(3):
        c = _natural_spline_axis(c, axis)
    return np.ascontiguousarray(c)


# ----------------------------------------------------------------------------- sampling


def _mesh_name(mesh) -> str:
    meta = getattr(mesh, "metadata", None) or {}
    return str(meta.get("file_name") or meta.get("name") or "<in-memory mesh>")


def check_watertight(mesh, name: str | None = None) -> None:
    """Raise ValueError unless ``mesh`` is a closed, watertight triangle mesh."""
    import trimesh

    name = name or _mesh_name(mesh)
    if not isinstance(mesh, trimesh.Trimesh):
        raise ValueError(
            f"mesh {name!r} is a {type(mesh).__name__}, not a trimesh.Trimesh: a mesh surface "
            "needs a closed, watertight triangle mesh")
    if len(mesh.faces) == 0:
        raise ValueError(f"mesh {name!r} has no faces: a mesh surface needs a closed, "
                         "watertight triangle mesh")
    if not mesh.is_watertight:
        counts = np.unique(trimesh.grouping.hashable_rows(mesh.edges_sorted),
                           return_counts=True)[1]
        why = f"{int(np.sum(counts == 1))} open edges, {int(np.sum(counts > 2))} non-manifold"
        raise ValueError(f"mesh {name!r} is not watertight ({why}): a mesh surface needs a "
                         "closed, watertight triangle mesh")


@_build_jit
def _tri_dist2(px, py, pz, tri, t):
    """Squared distance from p to triangle t (Ericson, Real-Time Collision Detection 5.1.5)."""
    ax, ay, az = tri[t, 0, 0], tri[t, 0, 1], tri[t, 0, 2]
    abx, aby, abz = tri[t, 1, 0] - ax, tri[t, 1, 1] - ay, tri[t, 1, 2] - az
    acx, acy, acz = tri[t, 2, 0] - ax, tri[t, 2, 1] - ay, tri[t, 2, 2] - az
    apx, apy, apz = px - ax, py - ay, pz - az
    d1 = abx * apx + aby * apy + abz * apz
    d2 = acx * apx + acy * apy + acz * apz
    if d1 <= 0.0 and d2 <= 0.0:
        return apx * apx + apy * apy + apz * apz
    bpx, bpy, bpz = apx - abx, apy - aby, apz - abz
    d3 = abx * bpx + aby * bpy + abz * bpz
    d4 = acx * bpx + acy * bpy + acz * bpz
    if d3 >= 0.0 and d4 <= d3:
        return bpx * bpx + bpy * bpy + bpz * bpz
    cpx, cpy, cpz = apx - acx, apy - acy, apz - acz
    d5 = abx * cpx + aby * cpy + abz * cpz
    d6 = acx * cpx + acy * cpy + acz * cpz
    if d6 >= 0.0 and d5 <= d6:
        return cpx * cpx + cpy * cpy + cpz * cpz
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        v = d1 / (d1 - d3)
        qx, qy, qz = apx - v * abx, apy - v * aby, apz - v * abz
        return qx * qx + qy * qy + qz * qz
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        w = d2 / (d2 - d6)
        qx, qy, qz = apx - w * acx, apy - w * acy, apz - w * acz
        return qx * qx + qy * qy + qz * qz
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        qx, qy, qz = bpx - w * (acx - abx), bpy - w * (acy - aby), bpz - w * (acz - abz)
        return qx * qx + qy * qy + qz * qz
    den = va + vb + vc
    if not den > 0.0:  # degenerate (zero-area) triangle: its vertices stand in
        return min(apx * apx + apy * apy + apz * apz, bpx * bpx + bpy * bpy + bpz * bpz,
                   cpx * cpx + cpy * cpy + cpz * cpz)
    v, w = vb / den, vc / den
    qx = apx - v * abx - w * acx
    qy = apy - v * aby - w * acy
    qz = apz - v * abz - w * acz
    return qx * qx + qy * qy + qz * qz


@_build_jit
def _band_dist2(tri, origin, h, band, d2, near):
    """Every triangle visits the grid points of its bounding box grown by ``band``: d2
    becomes the exact squared distance wherever the surface is within ``band``, ``near``
    the index of the closest triangle (-1 where no triangle came)."""
    n0, n1, n2 = d2.shape
    for t in range(tri.shape[0]):
        lo0 = min(tri[t, 0, 0], tri[t, 1, 0], tri[t, 2, 0]) - band - origin[0]
        lo1 = min(tri[t, 0, 1], tri[t, 1, 1], tri[t, 2, 1]) - band - origin[1]
        lo2 = min(tri[t, 0, 2], tri[t, 1, 2], tri[t, 2, 2]) - band - origin[2]
        hi0 = max(tri[t, 0, 0], tri[t, 1, 0], tri[t, 2, 0]) + band - origin[0]
        hi1 = max(tri[t, 0, 1], tri[t, 1, 1], tri[t, 2, 1]) + band - origin[1]
        hi2 = max(tri[t, 0, 2], tri[t, 1, 2], tri[t, 2, 2]) + band - origin[2]
        i0, i1 = max(int(math.ceil(lo0 / h)), 0), min(int(math.floor(hi0 / h)), n0 - 1)
        j0, j1 = max(int(math.ceil(lo1 / h)), 0), min(int(math.floor(hi1 / h)), n1 - 1)
        k0, k1 = max(int(math.ceil(lo2 / h)), 0), min(int(math.floor(hi2 / h)), n2 - 1)
        for i in range(i0, i1 + 1):
            px = origin[0] + i * h
            for j in range(j0, j1 + 1):
                py = origin[1] + j * h
                for k in range(k0, k1 + 1):
                    e = _tri_dist2(px, py, origin[2] + k * h, tri, t)
                    if e < d2[i, j, k]:
                        d2[i, j, k] = e
                        near[i, j, k] = t


@_build_jit
def _sweep(tri, origin, h, d2, near, di, dj, dk):
    """One fast-sweeping pass in the direction (di, dj, dk): every grid point tries the
    closest triangles of its 7 neighbours already visited in this pass."""
    n0, n1, n2 = d2.shape
    for ii in range(n0):
        i = ii if di > 0 else n0 - 1 - ii
        px = origin[0] + i * h
        for jj in range(n1):
            j = jj if dj > 0 else n1 - 1 - jj
            py = origin[1] + j * h
            for kk in range(n2):
                k = kk if dk > 0 else n2 - 1 - kk
                pz = origin[2] + k * h
                for m in range(1, 8):
                    a = i - di * (m & 1)
                    b = j - dj * ((m >> 1) & 1)
                    c = k - dk * ((m >> 2) & 1)
                    if a < 0 or a >= n0 or b < 0 or b >= n1 or c < 0 or c >= n2:
                        continue
                    t = near[a, b, c]
                    if t < 0 or t == near[i, j, k]:
                        continue
                    e = _tri_dist2(px, py, pz, tri, t)
                    if e < d2[i, j, k]:
                        d2[i, j, k] = e
                        near[i, j, k] = t


def _unsigned_distance(tri, origin, h, shape, band, rounds: int = 2) -> np.ndarray:
    """Distance of every grid point to the triangles.

    Exact within ``band`` of the surface (:func:`_band_dist2`); farther out the closest
    triangles are propagated by ``rounds`` of 8 fast sweeps (:func:`_sweep`, as in Bridson's
    SDFGen): exact or an upper bound off by a tiny fraction of the grid step.
    """
    shape = tuple(int(n) for n in shape)
    d2 = np.full(shape, np.inf)
    near = np.full(shape, -1, dtype=np.int64)
    origin = np.asarray(origin, float)
    _band_dist2(tri, origin, float(h), float(band), d2, near)
    if not np.all(d2 <= band * band):
        if np.all(near < 0):  # no grid point near the surface: seed with one vertex
            near[0, 0, 0] = 0
            d2[0, 0, 0] = _tri_dist2(origin[0], origin[1], origin[2], tri, 0)
        for _ in range(rounds):
            for di in (1, -1):
                for dj in (1, -1):
                    for dk in (1, -1):
                        _sweep(tri, origin, float(h), d2, near, di, dj, dk)
    return np.sqrt(d2)


def _fix_isolated_signs(sdf: np.ndarray, h: float) -> int:
    """Flip signs that no neighbour shares where |phi| > h (a ray test gone wrong); returns
    how many were fixed. Two neighbours of opposite sign are both within h of the surface."""
    s = np.sign(sdf)
    pad = np.pad(s, 1, mode="edge")
    vote = (pad[:-2, 1:-1, 1:-1] + pad[2:, 1:-1, 1:-1] + pad[1:-1, :-2, 1:-1]
            + pad[1:-1, 2:, 1:-1] + pad[1:-1, 1:-1, :-2] + pad[1:-1, 1:-1, 2:])
    bad = (np.abs(sdf) > 1.01 * h) & (s * vote <= -4)
    sdf[bad] = -sdf[bad]
    return int(bad.sum())


def _cache_dir() -> Path:
    env = os.environ.get("HAPTIC_LAB_CACHE")
    if env:
        return Path(env) / "sdf"
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "haptic-lab" / "sdf"


def _cache_key(mesh, spacing, resolution, padding) -> str:
    hsh = hashlib.sha256()
    hsh.update(np.ascontiguousarray(mesh.vertices, dtype=np.float64).tobytes())
    hsh.update(np.ascontiguousarray(mesh.faces, dtype=np.int64).tobytes())
    hsh.update(repr((SDF_VERSION, spacing, resolution, padding)).encode())
    return hsh.hexdigest()[:32]


def build_sdf_grid(mesh, spacing: float | None = None, resolution: int = 48,
                   padding: float | None = None, cache: bool = True,
                   ) -> tuple[np.ndarray, float, np.ndarray]:
    """Sample the signed distance of a watertight mesh once on a regular grid.

    Args:
        mesh: a closed, watertight ``trimesh.Trimesh`` (ValueError otherwise).
        spacing: grid step [mesh units]; default: the padded longest side / (resolution - 1).
        resolution: grid points along the longest padded side when ``spacing`` is None,
            in [8, 256].
        padding: margin around the mesh bounds [mesh units], >= 0; default 10 % of the
            longest side (>= 3 grid steps of free space around the object).
        cache: reuse a grid sampled before (in memory, and as .npz in ``$HAPTIC_LAB_CACHE/sdf``
            or ``~/.cache/haptic-lab/sdf``), keyed by the mesh data and these arguments.

    Returns:
        (origin (3,), spacing, samples (n0, n1, n2)): sample (i, j, k) at origin + (i, j, k)
        spacing, phi > 0 outside and < 0 inside (the opposite of trimesh's sign).
        :func:`spline_coefficients` turns ``samples`` into the kernel's ``grid``.
    """
    import trimesh

    check_watertight(mesh)
    if isinstance(resolution, bool) or not isinstance(resolution, (int, np.integer)) \
            or not 8 <= resolution <= 256:
        raise ValueError(
            f"resolution = {resolution!r} is not allowed: an integer in [8, 256]")
    lo, hi = mesh.bounds
    longest = float(np.max(hi - lo))
    if not (np.all(np.isfinite(mesh.vertices)) and longest > 0):
        raise ValueError(f"mesh {_mesh_name(mesh)!r} has no finite, non-zero extent")
    if padding is None:
        padding = 0.1 * longest
    if not (math.isfinite(padding) and padding >= 0):
        raise ValueError(f"padding = {padding!r} is not allowed: it must be >= 0 (mesh units)")
    if spacing is None:
        spacing = (longest + 2.0 * padding) / (resolution - 1)
    if not (math.isfinite(spacing) and spacing > 0):
        raise ValueError(f"spacing = {spacing!r} is not allowed: it must be > 0 (mesh units)")
    ext = (hi - lo) + 2.0 * padding
    shape = np.maximum(np.ceil(ext / spacing - 1e-9).astype(int) + 1, 4)
    if int(np.prod(shape)) > 256**3:
        raise ValueError(f"spacing = {spacing!r} is not allowed: the grid {tuple(shape)} "
                         f"would exceed 256^3 points")
    origin = 0.5 * (lo + hi) - 0.5 * (shape - 1) * spacing

    key = _cache_key(mesh, spacing, resolution, padding)
    if cache:
        if key in _MEMO:
            o, s, g = _MEMO[key]
            return o.copy(), s, g.copy()
        path = _cache_dir() / f"{key}.npz"
        try:
            with np.load(path) as z:
                o, s, g = z["origin"], float(z["spacing"]), z["samples"]
            _remember(key, o, s, g)
            return o.copy(), s, g.copy()
        except (OSError, KeyError, ValueError):
            pass

    tri = np.asarray(mesh.triangles, dtype=float)
    dist = _unsigned_distance(tri, origin, spacing, shape, band=2.5 * spacing)
    axes = [origin[a] + spacing * np.arange(shape[a]) for a in range(3)]
    pts = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    inside = np.asarray(mesh.contains(pts)).reshape(dist.shape)
    sdf = np.where(inside, -dist, dist)
    _fix_isolated_signs(sdf, spacing)
    spacing = float(spacing)
    if cache:
        _remember(key, origin, spacing, sdf)
        try:
            d = _cache_dir()
            d.mkdir(parents=True, exist_ok=True)
            tmp = d / f"{key}.{os.getpid()}.tmp.npz"
            np.savez_compressed(tmp, origin=origin, spacing=spacing, samples=sdf)
            os.replace(tmp, d / f"{key}.npz")
        except OSError:
            pass
    return origin.copy(), spacing, sdf.copy()


def _remember(key, origin, spacing, samples) -> None:
    if len(_MEMO) >= _MEMO_MAX:
        _MEMO.pop(next(iter(_MEMO)))
    _MEMO[key] = (np.asarray(origin, float).copy(), float(spacing), np.asarray(samples).copy())
