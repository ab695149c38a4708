"""Signed distance of a watertight triangle mesh, sampled once on a grid (surface kind "mesh").

Layout in ``sp`` (from index SP_MESH = 10): origin (3) [m], spacing (1) [m], grid shape (3).
"""

from __future__ import annotations

import math

from .jit import njit

SP_MESH = 10


@njit
def mesh_sdf_eval(sp, grid, x, y, z):
    """Trilinear interpolation of the sampled signed distance (phi, grad, Hessian = 0)."""
    o0, o1, o2, h = sp[SP_MESH], sp[SP_MESH + 1], sp[SP_MESH + 2], sp[SP_MESH + 3]
    n0, n1, n2 = grid.shape
    u = min(max((x - o0) / h, 0.0), n0 - 1.000001)
    v = min(max((y - o1) / h, 0.0), n1 - 1.000001)
    w = min(max((z - o2) / h, 0.0), n2 - 1.000001)
    i, j, k = int(math.floor(u)), int(math.floor(v)), int(math.floor(w))
    fu, fv, fw = u - i, v - j, w - k
    c000, c100 = grid[i, j, k], grid[i + 1, j, k]
    c010, c110 = grid[i, j + 1, k], grid[i + 1, j + 1, k]
    c001, c101 = grid[i, j, k + 1], grid[i + 1, j, k + 1]
    c011, c111 = grid[i, j + 1, k + 1], grid[i + 1, j + 1, k + 1]
    c00 = c000 * (1 - fu) + c100 * fu
    c10 = c010 * (1 - fu) + c110 * fu
    c01 = c001 * (1 - fu) + c101 * fu
    c11 = c011 * (1 - fu) + c111 * fu
    c0 = c00 * (1 - fv) + c10 * fv
    c1 = c01 * (1 - fv) + c11 * fv
    phi = c0 * (1 - fw) + c1 * fw
    gx = ((c100 - c000) * (1 - fv) * (1 - fw) + (c110 - c010) * fv * (1 - fw)
          + (c101 - c001) * (1 - fv) * fw + (c111 - c011) * fv * fw) / h
    gy = ((c10 - c00) * (1 - fw) + (c11 - c01) * fw) / h
    gz = (c1 - c0) / h
    return phi, gx, gy, gz, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
