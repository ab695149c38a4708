"""Constraint surfaces: phi, gradient and Hessian of every kind, the mesh signed distance."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from haptic_model import mesh_sdf
from haptic_model.mesh_sdf import (
    SP_MESH,
    build_sdf_grid,
    mesh_sdf_eval,
    pack_mesh_sdf,
    spline_coefficients,
)
from haptic_model.surfaces import (
    KIND_MESH,
    MESH_PRIMITIVES,
    SP_SIZE,
    MeshSurface,
    Plane,
    Sphere,
    Wavy,
    surface_eval,
)

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module", autouse=True)
def _private_sdf_cache(tmp_path_factory):
    """Grids go to a throw-away cache, not ~/.cache."""
    mp = pytest.MonkeyPatch()
    mp.setenv("HAPTIC_LAB_CACHE", str(tmp_path_factory.mktemp("sdf-cache")))
    mp.setattr(mesh_sdf, "_MEMO", {})
    mp.setattr(mesh_sdf, "_SPLINE_MEMO", {})
    yield
    mp.undo()


@pytest.fixture(scope="module")
def torus(_private_sdf_cache):
    return MeshSurface(primitive="torus", center=(0.16, 0.0, -0.16), scale=0.06, resolution=48)


@pytest.fixture(scope="module")
def box(_private_sdf_cache):
    return MeshSurface(primitive="box", center=(0.15, 0.02, -0.12), scale=0.03, resolution=40)


def _analytic():
    return {
        "plane": Plane(point=(0.16, 0.0, -0.10), normal=(0.2, -0.1, 1.0)),
        "sphere": Sphere(center=(0.16, 0.0, -0.16), radius=0.06),
        "wavy": Wavy(
            origin=(0.16, 0.0, -0.10), amplitude=0.005, wavelength_x=0.05, wavelength_y=0.07
        ),
    }


def _ev(s, x):
    kind, sp, grid = s.pack()
    return np.array(surface_eval(kind, sp, grid, x[0], x[1], x[2]))


def _hess(r):
    return np.array([[r[4], r[5], r[6]], [r[5], r[7], r[8]], [r[6], r[8], r[9]]])


def _near_surface_points(s, n, rng, band):
    """n points within +-band of phi = 0: mesh vertices pushed along the gradient."""
    v = s.mesh().vertices
    v = v[rng.choice(len(v), size=min(n, len(v)), replace=False)]
    out = []
    for x in v:
        g = _ev(s, x)[1:4]
        out.append(x + rng.uniform(-band, band) * g / np.linalg.norm(g))
    return np.array(out)


def _check_derivatives(s, pts, eps=1e-6):
    """Worst gradient error (vs FD of phi) and Hessian error (vs FD of grad), relative."""
    eg = eh = 0.0
    for x in pts:
        r = _ev(s, x)
        g, H = r[1:4], _hess(r)
        g_fd, H_fd = np.zeros(3), np.zeros((3, 3))
        for i in range(3):
            dx = np.zeros(3)
            dx[i] = eps
            rp, rm = _ev(s, x + dx), _ev(s, x - dx)
            g_fd[i] = (rp[0] - rm[0]) / (2 * eps)
            H_fd[:, i] = (rp[1:4] - rm[1:4]) / (2 * eps)
        eg = max(eg, np.max(np.abs(g - g_fd)) / max(1.0, np.max(np.abs(g))))
        eh = max(eh, np.max(np.abs(H - H_fd)) / max(1.0, np.max(np.abs(H))))
        assert np.allclose(H, H.T)
    return eg, eh


# ----------------------------------------------------------------------------- derivatives


@pytest.mark.parametrize("name", ["plane", "sphere", "wavy"])
def test_analytic_derivatives_match_finite_differences(name):
    s = _analytic()[name]
    pts = _near_surface_points(s, 150, np.random.default_rng(1), band=0.01)
    eg, eh = _check_derivatives(s, pts)
    assert eg < 1e-7
    assert eh < 1e-5


@pytest.mark.parametrize("which", ["torus", "box"])
def test_mesh_derivatives_match_finite_differences(which, request):
    s = request.getfixturevalue(which)
    rng = np.random.default_rng(2)
    pts = _near_surface_points(s, 200, rng, band=3 * s.spacing)
    # and anywhere in and around the grid box, outside it included
    kind, sp, grid = s.pack()
    o, h = sp[SP_MESH : SP_MESH + 3], sp[SP_MESH + 3]
    size = (np.array(grid.shape) - 3) * h
    pts = np.vstack([pts, o + rng.uniform(-0.3, 1.3, (200, 3)) * size])
    eg, eh = _check_derivatives(s, pts)
    assert eg < 1e-6
    assert eh < 1e-3


def test_analytic_phi_closed_forms():
    rng = np.random.default_rng(3)
    s = _analytic()
    n = np.array(s["plane"].normal)
    assert np.isclose(np.linalg.norm(n), 1.0)
    for x in rng.uniform(-0.2, 0.2, (50, 3)) + [0.16, 0, -0.1]:
        assert math.isclose(s["plane"].phi(x), n @ (x - [0.16, 0.0, -0.10]), abs_tol=1e-15)
        kx, ky = 2 * np.pi / 0.05, 2 * np.pi / 0.07
        hgt = -0.10 + 0.005 * np.sin(kx * (x[0] - 0.16)) * np.cos(ky * x[1])
        assert math.isclose(s["wavy"].phi(x), x[2] - hgt, abs_tol=1e-15)


def test_plane_and_wavy_phi_are_their_closed_forms_wherever_they_are_placed():
    # point / origin off every axis: phi is measured from them, not from the world's origin
    rng = np.random.default_rng(9)
    for _ in range(20):
        p0 = rng.uniform(-0.2, 0.2, 3)
        n = rng.normal(size=3)
        plane = Plane(point=tuple(p0), normal=tuple(n))
        n = n / np.linalg.norm(n)
        a, lx, ly = rng.uniform(0.001, 0.01), rng.uniform(0.02, 0.1), rng.uniform(0.02, 0.1)
        wavy = Wavy(origin=tuple(p0), amplitude=a, wavelength_x=lx, wavelength_y=ly)
        for x in p0 + rng.uniform(-0.1, 0.1, (10, 3)):
            assert math.isclose(plane.phi(x), n @ (x - p0), abs_tol=1e-15)
            hgt = p0[2] + a * np.sin(2 * np.pi * (x[0] - p0[0]) / lx) * np.cos(
                2 * np.pi * (x[1] - p0[1]) / ly
            )
            assert math.isclose(wavy.phi(x), x[2] - hgt, abs_tol=1e-15)


def test_sphere_phi_is_exactly_the_distance():
    s = Sphere(center=(0.1, -0.05, -0.2), radius=0.04)
    rng = np.random.default_rng(4)
    u = rng.normal(size=(200, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    d = rng.uniform(-0.035, 0.1, 200)
    for ui, di in zip(u, d):
        x = np.array(s.center) + (s.radius + di) * ui
        assert math.isclose(s.phi(x), di, abs_tol=1e-15)
        assert np.allclose(s.gradient(x), ui, atol=1e-12)


# ----------------------------------------------------------------------------- mesh sdf


def _true_signed_distance(mesh, pts):
    """Ours: > 0 outside (trimesh: > 0 inside)."""
    return -trimesh.proximity.signed_distance(mesh, pts)


@pytest.mark.parametrize("which", ["torus", "box"])
def test_mesh_sign_and_distance(which, request):
    s = request.getfixturevalue(which)
    m, h = s.mesh(), s.spacing
    rng = np.random.default_rng(5)
    lo, hi = m.bounds
    pts = rng.uniform(lo - 0.3 * (hi - lo), hi + 0.3 * (hi - lo), (600, 3))
    pts = np.vstack([pts, _near_surface_points(s, 200, rng, band=2 * h)])
    phi = np.array([s.phi(x) for x in pts])
    true = _true_signed_distance(m, pts)
    inside = m.contains(pts)
    well = np.abs(true) > h
    assert np.all(phi[well & inside] < 0)
    assert np.all(phi[well & ~inside] > 0)
    assert np.sum(well & inside) > 20 and np.sum(well & ~inside) > 100
    near = np.abs(true) < 3 * h
    assert np.max(np.abs(phi - true)[near]) < 0.25 * h
    # in the rest of the grid box within one grid step (inside: the creases are rounded)
    kind, sp, grid = s.pack()
    o = sp[SP_MESH : SP_MESH + 3]
    top = o + (np.array(grid.shape) - 3) * h
    out = np.linalg.norm(pts - np.clip(pts, o, top), axis=1)  # distance to the grid box
    assert np.sum(out == 0) > 150 and np.sum(out > 0) > 50
    assert np.max(np.abs(phi - true)[out == 0]) < h
    # beyond it phi(clamped) + distance to the box: an upper bound, tight near the box
    assert np.all(phi[out > 0] > true[out > 0] - 0.1 * h)
    assert np.all(phi[out > 0] < true[out > 0] + 2 * out[out > 0] + 0.1 * h)


def test_mesh_matches_sphere_it_approximates():
    c = (0.16, 0.0, -0.16)
    mesh_s = MeshSurface(primitive="icosphere", center=c, scale=0.06, resolution=48)
    sph = Sphere(center=c, radius=0.06)
    pts = _near_surface_points(sph, 200, np.random.default_rng(6), band=0.005)
    for x in pts:
        assert abs(mesh_s.phi(x) - sph.phi(x)) < 0.05 * mesh_s.spacing
        assert np.allclose(mesh_s.gradient(x), sph.gradient(x), atol=0.02)


def test_sampled_grid_is_exact_near_the_surface(torus):
    m = trimesh.creation.torus(
        major_radius=0.7, minor_radius=0.3, major_sections=64, minor_sections=32
    )
    origin, h, samples = build_sdf_grid(m, resolution=48)
    idx = np.random.default_rng(7).integers(0, samples.shape, (400, 3))
    pts = origin + idx * h
    true = _true_signed_distance(m, pts)
    got = samples[tuple(idx.T)]
    near = np.abs(true) <= 2.5 * h
    assert near.sum() > 20
    assert np.allclose(got[near], true[near], atol=1e-9)
    assert np.max(np.abs(got - true)) < 0.1 * h
    assert np.all(np.sign(got[~near]) == np.sign(true[~near]))


def test_spline_interpolates_samples_and_reproduces_linear_fields():
    rng = np.random.default_rng(8)
    samples = rng.normal(size=(6, 7, 8))
    coeffs = spline_coefficients(samples)
    assert coeffs.shape == (8, 9, 10)
    sp = np.zeros(SP_SIZE)
    o, h = np.array([0.1, -0.2, 0.05]), 0.01
    pack_mesh_sdf(sp, o, h, coeffs)
    assert list(sp[SP_MESH + 4 : SP_MESH + 7]) == [6, 7, 8]
    for i, j, k in rng.integers(0, (6, 7, 8), (50, 3)):
        x = o + h * np.array([i, j, k])
        assert math.isclose(mesh_sdf_eval(sp, coeffs, *x)[0], samples[i, j, k], abs_tol=1e-12)
    a, b = np.array([0.3, -1.2, 0.7]), 0.02
    lin = np.einsum("i,ijkl->jkl", a, o[:, None, None, None] + h * np.indices((6, 7, 8))) + b
    cl = spline_coefficients(lin)
    for x in o + rng.uniform(0, 1, (50, 3)) * h * np.array([5, 6, 7]):
        r = mesh_sdf_eval(sp, cl, *x)
        assert math.isclose(r[0], a @ x + b, abs_tol=1e-12)
        assert np.allclose(r[1:4], a, atol=1e-10)
        assert np.allclose(r[4:], 0.0, atol=1e-8)


def test_mesh_outside_grid_extends_continuously(torus):
    kind, sp, grid = torus.pack()
    o, h = sp[SP_MESH : SP_MESH + 3], sp[SP_MESH + 3]
    top = o + (np.array(grid.shape) - 3) * h
    mid = 0.5 * (o + top)
    for axis in range(3):
        for face, sign in ((o[axis], -1.0), (top[axis], 1.0)):
            x = mid.copy()
            x[axis] = face
            vals = []
            for t in (-1e-9, 1e-9, 0.01, 0.1, 1.0):
                y = x.copy()
                y[axis] += sign * t
                vals.append(surface_eval(kind, sp, grid, *y)[0])
            assert abs(vals[0] - vals[1]) < 1e-8  # continuous at the box face
            assert vals[1] > 0 and np.all(np.diff(vals[1:]) > 0)  # grows outwards
            assert math.isclose(vals[-1] - vals[-2], 0.9, rel_tol=1e-6)  # unit slope
    far = surface_eval(kind, sp, grid, *(mid + [2.0, 1.0, 0.5]))
    assert math.isclose(far[0], np.linalg.norm([2.0, 1.0, 0.5]) - 0.06, rel_tol=0.05)
    assert math.isclose(np.linalg.norm(far[1:4]), 1.0, rel_tol=1e-6)


def test_mesh_pack_is_cached_and_scales_with_the_mesh(torus):
    k1, sp1, g1 = torus.pack()
    k2, sp2, g2 = torus.pack()
    assert k1 == k2 == KIND_MESH and g1 is g2 and np.array_equal(sp1, sp2)
    big = MeshSurface(primitive="torus", center=(0.0, 0.1, 0.0), scale=0.12, resolution=48)
    x_unit = np.array([0.85, 0.2, 0.1])  # a point in mesh units
    a = torus.phi(np.array(torus.center) + torus.scale * x_unit)
    b = big.phi(np.array(big.center) + big.scale * x_unit)
    assert math.isclose(b, 2 * a, rel_tol=1e-9)
    assert math.isclose(big.spacing, 2 * torus.spacing, rel_tol=1e-12)


def test_sdf_grid_disk_cache_roundtrip(monkeypatch):
    m = trimesh.creation.capsule(height=1.0, radius=0.5, count=[16, 8])
    o1, h1, s1 = build_sdf_grid(m, resolution=24)
    files = list((Path(os.environ["HAPTIC_LAB_CACHE"]) / "sdf").glob("*.npz"))
    assert files
    monkeypatch.setattr(mesh_sdf, "_MEMO", {})
    o2, h2, s2 = build_sdf_grid(m, resolution=24)  # from the .npz
    assert h1 == h2 and np.array_equal(o1, o2) and np.array_equal(s1, s2)
    o3, h3, s3 = build_sdf_grid(m, resolution=24, cache=False)
    assert np.allclose(s3, s1)


def test_mesh_from_file_equals_primitive(tmp_path, torus):
    m = trimesh.creation.torus(
        major_radius=0.7, minor_radius=0.3, major_sections=64, minor_sections=32
    )
    path = tmp_path / "torus.stl"
    m.export(path)
    s = MeshSurface(path=str(path), center=torus.center, scale=torus.scale, resolution=48)
    assert s.mesh().is_watertight
    for x in _near_surface_points(torus, 30, np.random.default_rng(9), band=0.01):
        assert abs(s.phi(x) - torus.phi(x)) < 1e-6


def test_every_primitive_builds():
    for prim in MESH_PRIMITIVES:
        s = MeshSurface(primitive=prim, resolution=24)
        assert s.phi(s.center) < 0 or prim == "torus"
        assert s.phi(np.array(s.center) + [0.0, 0.0, 0.2]) > 0


# ----------------------------------------------------------------------------- display meshes


@pytest.mark.parametrize("name", ["plane", "sphere", "wavy"])
def test_display_mesh_lies_on_the_surface(name):
    s = _analytic()[name]
    m = s.mesh()
    assert isinstance(m, trimesh.Trimesh) and len(m.faces) > 0
    phi = np.array([s.phi(v) for v in m.vertices])
    assert np.max(np.abs(phi)) < 1e-12


@pytest.mark.parametrize("which", ["torus", "box"])
def test_mesh_surface_display_mesh_lies_on_phi_zero(which, request):
    s = request.getfixturevalue(which)
    m = s.mesh()
    assert isinstance(m, trimesh.Trimesh) and m.is_watertight
    phi = np.array([s.phi(v) for v in m.vertices])
    assert np.max(np.abs(phi)) < 0.25 * s.spacing


# ----------------------------------------------------------------------------- validation


def _open_box():
    m = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    m.update_faces(np.arange(len(m.faces)) != 0)
    assert not m.is_watertight
    return m


def test_non_watertight_mesh_is_rejected(tmp_path):
    with pytest.raises(ValueError, match="watertight"):
        build_sdf_grid(_open_box())
    path = tmp_path / "open.stl"
    _open_box().export(path)
    with pytest.raises(ValueError, match=r"path = .*open\.stl.*not watertight"):
        MeshSurface(path=str(path))


@pytest.mark.parametrize(
    "make, param",
    [
        (lambda: Plane(normal=(0.0, 0.0, 0.0)), "normal"),
        (lambda: Plane(point=(0.0, math.nan, 0.0)), "point"),
        (lambda: Sphere(radius=-0.01), "radius"),
        (lambda: Sphere(radius=0.0), "radius"),
        (lambda: Wavy(wavelength_x=0.0), "wavelength_x"),
        (lambda: Wavy(wavelength_y=-1.0), "wavelength_y"),
        (lambda: Wavy(amplitude=-0.001), "amplitude"),
        (lambda: MeshSurface(scale=0.0), "scale"),
        (lambda: MeshSurface(scale=math.inf), "scale"),
        (lambda: MeshSurface(resolution=4), "resolution"),
        (lambda: MeshSurface(resolution=48.0), "resolution"),
        (lambda: MeshSurface(primitive="blob"), "primitive"),
        (lambda: MeshSurface(center=(0.0, math.nan, 0.0)), "center"),
        (lambda: MeshSurface(center=(0.0, 0.0)), "center"),
        (lambda: MeshSurface(path="no/such/mesh.stl"), "path"),
        (lambda: build_sdf_grid(trimesh.creation.box(), resolution=2), "resolution"),
        (lambda: build_sdf_grid(trimesh.creation.box(), padding=-1.0), "padding"),
    ],
)
def test_bad_parameters_name_the_parameter(make, param):
    with pytest.raises(ValueError, match=rf"^{param} = .* is not allowed"):
        make()


def test_unreadable_mesh_file_names_path(tmp_path):
    path = tmp_path / "junk.stl"
    path.write_bytes(b"this is not a mesh")
    with pytest.raises(ValueError, match="^path = "):
        MeshSurface(path=str(path))


# ----------------------------------------------------------------------------- plain Python


def test_mesh_kernel_runs_as_plain_python(torus):
    """HAPTIC_LAB_NO_JIT=1: the same source, uncompiled, gives the same numbers."""
    kind, sp, grid = torus.pack()
    rng = np.random.default_rng(10)
    pts = np.array(torus.center) + rng.uniform(-0.1, 0.1, (5, 3))
    expected = [list(surface_eval(kind, sp, grid, *x)) for x in pts]
    code = (
        "import json, sys, numpy as np\n"
        "from haptic_model import jit\n"
        "from haptic_model.surfaces import MeshSurface, surface_eval\n"
        "assert not jit.JIT\n"
        "s = MeshSurface(primitive='torus', center=(0.16, 0.0, -0.16), scale=0.06)\n"
        "k, sp, g = s.pack()\n"
        "pts = json.loads(sys.argv[1])\n"
        "print(json.dumps([list(surface_eval(k, sp, g, *x)) for x in pts]))\n"
    )
    env = dict(os.environ, HAPTIC_LAB_NO_JIT="1")
    out = subprocess.run(
        [sys.executable, "-c", code, json.dumps(pts.tolist())],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert np.allclose(got, expected, rtol=1e-9, atol=1e-12)
