"""Constraint surfaces phi(x) = 0 of eq. (2), with gradient and Hessian (for J_phi and J_phi').

Convention: phi > 0 outside the object (free space), phi < 0 inside (penetration, phase c);
grad phi points out of the object. All coordinates in the world frame of
:mod:`haptic_model.device` [m].

Each surface packs into ``(kind, sp, grid)`` for the compiled kernel :func:`surface_eval`:
``kind`` an int, ``sp`` a float vector of parameters (layout ``SP_*``), ``grid`` a 3-D float
array (for a mesh the tricubic B-spline coefficients of its sampled signed distance, see
:mod:`haptic_model.mesh_sdf`; a 1x1x1 dummy for analytic surfaces).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .jit import njit
from .mesh_sdf import check_watertight, mesh_sdf_eval, pack_mesh_sdf, sdf_spline_grid

KIND_PLANE, KIND_SPHERE, KIND_WAVY, KIND_MESH = 0, 1, 2, 3
KINDS = {"plane": KIND_PLANE, "sphere": KIND_SPHERE, "wavy": KIND_WAVY, "mesh": KIND_MESH}

# Layout of ``sp``.
SP_P = 0  # 0..2: plane point / sphere centre / wavy origin
SP_N = 3  # 3..5: plane unit normal
SP_R = 6  # sphere radius
SP_A = 7  # wavy amplitude
SP_LX = 8  # wavy wavelength along x
SP_LY = 9  # wavy wavelength along y (0 = no variation along y)
SP_MESH = 10  # 10..16: mesh SDF grid (origin 3, spacing 1, sample shape 3)
SP_SIZE = 20

_DUMMY_GRID = np.zeros((1, 1, 1))


@njit
def _plane_eval(sp, x, y, z):
    nx, ny, nz = sp[SP_N], sp[SP_N + 1], sp[SP_N + 2]
    phi = nx * (x - sp[SP_P]) + ny * (y - sp[SP_P + 1]) + nz * (z - sp[SP_P + 2])
    return phi, nx, ny, nz, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0


@njit
def _sphere_eval(sp, x, y, z):
    dx, dy, dz = x - sp[SP_P], y - sp[SP_P + 1], z - sp[SP_P + 2]
    d = math.sqrt(dx * dx + dy * dy + dz * dz)
    if d < 1e-12:
        d = 1e-12
    ux, uy, uz = dx / d, dy / d, dz / d
    inv = 1.0 / d
    return (
        d - sp[SP_R],
        ux,
        uy,
        uz,
        (1.0 - ux * ux) * inv,
        -ux * uy * inv,
        -ux * uz * inv,
        (1.0 - uy * uy) * inv,
        -uy * uz * inv,
        (1.0 - uz * uz) * inv,
    )


@njit
def _wavy_eval(sp, x, y, z):
    a = sp[SP_A]
    kx = 2.0 * math.pi / sp[SP_LX]
    ly = sp[SP_LY]
    ky = 2.0 * math.pi / ly if ly > 0.0 else 0.0
    u, v = kx * (x - sp[SP_P]), ky * (y - sp[SP_P + 1])
    su, cu, sv, cv = math.sin(u), math.cos(u), math.sin(v), math.cos(v)
    h = a * su * cv
    hx, hy = a * kx * cu * cv, -a * ky * su * sv
    hxx, hxy, hyy = -a * kx * kx * su * cv, -a * kx * ky * cu * sv, -a * ky * ky * su * cv
    return z - sp[SP_P + 2] - h, -hx, -hy, 1.0, -hxx, -hxy, 0.0, -hyy, 0.0, 0.0


@njit(from_python=True)
def surface_eval(kind, sp, grid, x, y, z):
    """phi(x), grad phi and the Hessian (xx, xy, xz, yy, yz, zz) of eq. (2) at one point."""
    if kind == KIND_PLANE:
        return _plane_eval(sp, x, y, z)
    if kind == KIND_SPHERE:
        return _sphere_eval(sp, x, y, z)
    if kind == KIND_WAVY:
        return _wavy_eval(sp, x, y, z)
    return mesh_sdf_eval(sp, grid, x, y, z)


def _finite(name, value):
    if not np.all(np.isfinite(np.asarray(value, float))):
        raise ValueError(f"{name} = {value!r} is not allowed: it must be finite")


@dataclass
class Surface:
    """Base of the constraint surfaces: numpy access to the kernel and a display mesh."""

    def pack(self) -> tuple[int, np.ndarray, np.ndarray]:
        raise NotImplementedError

    def _eval(self, x):
        kind, sp, grid = self.pack()
        x = np.asarray(x, float)
        return surface_eval(kind, sp, grid, x[0], x[1], x[2])

    def phi(self, x) -> float:
        """phi(x) [m-like]: > 0 outside, < 0 inside."""
        return float(self._eval(x)[0])

    def gradient(self, x) -> np.ndarray:
        """grad phi, shape (3,)."""
        return np.array(self._eval(x)[1:4])

    def hessian(self, x) -> np.ndarray:
        """Hessian of phi, shape (3, 3)."""
        _, _, _, _, xx, xy, xz, yy, yz, zz = self._eval(x)
        return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])

    def mesh(self):
        """A trimesh.Trimesh of the surface for display."""
        raise NotImplementedError


@dataclass
class Plane(Surface):
    """Plane through ``point`` with outward unit ``normal`` (phi = n . (x - p)).

    Attributes:
        point: a point of the plane [m].
        normal: outward normal (normalised on construction) [-].
        size: side of the displayed square patch [m].
    """

    point: tuple[float, float, float] = (0.16, 0.0, -0.10)
    normal: tuple[float, float, float] = (0.0, 0.0, 1.0)
    size: float = 0.2

    def __post_init__(self):
        _finite("point", self.point)
        n = np.asarray(self.normal, float)
        _finite("normal", n)
        norm = float(np.linalg.norm(n))
        if norm < 1e-9:
            raise ValueError(f"normal = {self.normal!r} is not allowed: it must be non-zero")
        self.normal = tuple(float(v) for v in n / norm)
        self.point = tuple(float(v) for v in self.point)
        if not self.size > 0:
            raise ValueError(f"size = {self.size!r} is not allowed: it must be > 0 m")

    def pack(self):
        sp = np.zeros(SP_SIZE)
        sp[SP_P : SP_P + 3] = self.point
        sp[SP_N : SP_N + 3] = self.normal
        return KIND_PLANE, sp, _DUMMY_GRID

    def mesh(self, divisions: int = 24):
        import trimesh

        n = np.asarray(self.normal)
        a = np.cross(n, [1.0, 0.0, 0.0])
        if np.linalg.norm(a) < 1e-6:
            a = np.cross(n, [0.0, 1.0, 0.0])
        a /= np.linalg.norm(a)
        b = np.cross(n, a)
        s = np.linspace(-self.size / 2, self.size / 2, divisions + 1)
        uu, vv = np.meshgrid(s, s, indexing="ij")
        verts = np.asarray(self.point) + uu.reshape(-1, 1) * a + vv.reshape(-1, 1) * b
        faces = _grid_faces(divisions + 1, divisions + 1)
        return trimesh.Trimesh(verts, faces, process=False)


@dataclass
class Sphere(Surface):
    """Sphere of ``radius`` about ``center`` (phi = |x - c| - R, a signed distance).

    Attributes:
        center: centre [m].
        radius: radius [m].
    """

    center: tuple[float, float, float] = (0.16, 0.0, -0.16)
    radius: float = 0.06

    def __post_init__(self):
        _finite("center", self.center)
        self.center = tuple(float(v) for v in self.center)
        if not (self.radius > 0 and math.isfinite(self.radius)):
            raise ValueError(f"radius = {self.radius!r} is not allowed: it must be > 0 m")

    def pack(self):
        sp = np.zeros(SP_SIZE)
        sp[SP_P : SP_P + 3] = self.center
        sp[SP_R] = self.radius
        return KIND_SPHERE, sp, _DUMMY_GRID

    def mesh(self):
        import trimesh

        m = trimesh.creation.icosphere(subdivisions=4, radius=self.radius)
        m.apply_translation(self.center)
        return m


@dataclass
class Wavy(Surface):
    """Sinusoidal surface z = z0 + A sin(2 pi (x - x0)/lx) cos(2 pi (y - y0)/ly).

    phi = z - height(x, y); ``wavelength_y = 0`` makes it vary along x only.

    Attributes:
        origin: (x0, y0, z0) [m].
        amplitude: A [m].
        wavelength_x: lx [m].
        wavelength_y: ly [m] (0 = constant along y).
        size: side of the displayed patch [m].
    """

    origin: tuple[float, float, float] = (0.16, 0.0, -0.10)
    amplitude: float = 0.005
    wavelength_x: float = 0.05
    wavelength_y: float = 0.0
    size: float = 0.2

    def __post_init__(self):
        _finite("origin", self.origin)
        self.origin = tuple(float(v) for v in self.origin)
        if not (self.amplitude >= 0 and math.isfinite(self.amplitude)):
            raise ValueError(f"amplitude = {self.amplitude!r} is not allowed: it must be >= 0 m")
        if not self.wavelength_x > 0:
            raise ValueError(
                f"wavelength_x = {self.wavelength_x!r} is not allowed: it must be > 0 m"
            )
        if not self.wavelength_y >= 0:
            raise ValueError(
                f"wavelength_y = {self.wavelength_y!r} is not allowed: it must be >= 0 m "
                "(0 = no variation along y)"
            )

    def pack(self):
        sp = np.zeros(SP_SIZE)
        sp[SP_P : SP_P + 3] = self.origin
        sp[SP_A] = self.amplitude
        sp[SP_LX] = self.wavelength_x
        sp[SP_LY] = self.wavelength_y
        return KIND_WAVY, sp, _DUMMY_GRID

    def mesh(self, divisions: int = 80):
        import trimesh

        x0, y0, _ = self.origin
        s = np.linspace(-self.size / 2, self.size / 2, divisions + 1)
        xx, yy = np.meshgrid(x0 + s, y0 + s, indexing="ij")
        zz = np.empty_like(xx)
        kind, sp, grid = self.pack()
        for i in range(xx.shape[0]):
            for j in range(xx.shape[1]):
                # phi is z - h(x, y): h = z - phi at z = 0
                zz[i, j] = -surface_eval(kind, sp, grid, xx[i, j], yy[i, j], 0.0)[0]
        verts = np.column_stack([xx.ravel(), yy.ravel(), zz.ravel()])
        return trimesh.Trimesh(verts, _grid_faces(divisions + 1, divisions + 1), process=False)


def _grid_faces(nu: int, nv: int) -> np.ndarray:
    """Two triangles per cell of an nu x nv vertex grid (row-major), normals towards +n."""
    idx = np.arange(nu * nv).reshape(nu, nv)
    a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
    c, d = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    return np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])


# ----------------------------------------------------------------------------- mesh

MESH_PRIMITIVES = ("box", "icosphere", "capsule", "cylinder", "torus")
MESH_RESOLUTION_RANGE = (8, 160)
#: what a resolution costs (icosphere of 1,280 faces, 2-core machine, first build, no cache):
#: the grid holds resolution^3 samples, 8 bytes each, twice (samples and spline coefficients)
MESH_RESOLUTION_COST = (
    "32: 2 s; 48: 7 s; 96: 32 s, 7 MB a grid; 160: 98 s, 33 MB a grid and "
    "1.8 GB peak while sampling"
)
#: most faces a mesh surface may have, and what faces cost (signed distance at resolution 48,
#: 2-core machine): 5,120 faces 4 s, 81,920 faces 15 s, 327,680 faces 25 s (plus loading and
#: the watertight check, and a browser that draws every face)
MAX_MESH_FACES = 100_000
#: largest mesh file read [bytes] (a binary STL of 100,000 faces is 5 MB)
MAX_MESH_BYTES = 64 * 1024 * 1024


def _primitive_mesh(name: str):
    """A trimesh.creation solid in mesh units, centred at 0 and spanning [-1, 1] along its
    longest axis (so ``scale`` is its half-size in metres)."""
    import trimesh

    c = trimesh.creation
    if name == "box":
        return c.box(extents=(2.0, 2.0, 2.0))
    if name == "icosphere":
        return c.icosphere(subdivisions=4, radius=1.0)
    if name == "capsule":  # along z: radius 0.5, total length 2
        return c.capsule(height=1.0, radius=0.5, count=[32, 16])
    if name == "cylinder":  # along z: radius 1, height 2
        return c.cylinder(radius=1.0, height=2.0, sections=64)
    return c.torus(major_radius=0.7, minor_radius=0.3, major_sections=64, minor_sections=32)


def _resolve_mesh_path(path: str) -> Path:
    """``path`` as given, else relative to the bundled ``assets/`` and ``assets/meshes/``."""
    p = Path(path).expanduser()
    if p.is_file():
        return p.resolve()
    if p.is_dir():
        raise ValueError(f"path = {path!r} is not allowed: it is a folder, not a mesh file")
    tried = [str(p)]
    if not p.is_absolute():
        try:
            from .resources import assets_dir

            base = assets_dir()
        except FileNotFoundError:
            base = None
        if base is not None:
            for cand in (base / p, base / "meshes" / p):
                if cand.is_file():
                    return cand.resolve()
                tried.append(str(cand))
    raise ValueError(
        f"path = {path!r} is not allowed: no such mesh file (looked for {', '.join(tried)})"
    )


@dataclass
class MeshSurface(Surface):
    """A closed triangle mesh: phi is its signed distance, sampled once on a grid and
    interpolated by a C2 tricubic B-spline (:mod:`haptic_model.mesh_sdf`).

    World coordinates of a mesh vertex v: ``center + scale * v``.

    Attributes:
        path: a watertight mesh file loadable by ``trimesh.load`` (STL, OBJ, PLY, ...), as
            given or relative to the bundled ``assets/`` or ``assets/meshes/``; None (or "")
            uses ``primitive``.
        primitive: when no path: one of MESH_PRIMITIVES, built in mesh units spanning
            [-1, 1] along the longest axis ("icosphere" radius 1, "box" side 2, "capsule"
            radius 0.5 length 2 along z, "cylinder" radius 1 height 2 along z, "torus" radii
            0.7 / 0.3 about z).
        center: translation [m].
        scale: [m per mesh unit] (> 0).
        resolution: signed-distance grid points along the longest (padded) side [-], an
            integer in MESH_RESOLUTION_RANGE; the grid step is about 1.2 x size / resolution.
    """

    path: str | None = None
    primitive: str = "icosphere"
    center: tuple[float, float, float] = (0.16, 0.0, -0.16)
    scale: float = 0.06
    resolution: int = 48

    def __post_init__(self):
        # caches, plain attributes (not dataclass fields: asdict / replace ignore them)
        self._unit = None  # ((path, primitive), mesh in mesh units)
        self._packed = None  # (key of the parameters, sp, grid)
        if self.path is not None and not isinstance(self.path, (str, Path)):
            raise ValueError(f"path = {self.path!r} is not allowed: a file name or None")
        if self.path is not None and str(self.path) == "":
            self.path = None
        if self.path is not None:
            self.path = str(self.path)
        elif self.primitive not in MESH_PRIMITIVES:
            raise ValueError(
                f"primitive = {self.primitive!r} is not allowed: choose one of "
                f"{list(MESH_PRIMITIVES)} (or give a mesh file as path)"
            )
        c = np.asarray(self.center, float)
        if c.shape != (3,):
            raise ValueError(f"center = {self.center!r} is not allowed: it must be 3 numbers [m]")
        _finite("center", c)
        self.center = tuple(float(v) for v in c)
        if not (
            isinstance(self.scale, (int, float, np.floating))
            and self.scale > 0
            and math.isfinite(self.scale)
        ):
            raise ValueError(
                f"scale = {self.scale!r} is not allowed: it must be > 0 m per mesh unit"
            )
        self.scale = float(self.scale)
        lo, hi = MESH_RESOLUTION_RANGE
        if (
            isinstance(self.resolution, bool)
            or not isinstance(self.resolution, (int, np.integer))
            or not lo <= self.resolution <= hi
        ):
            raise ValueError(
                f"resolution = {self.resolution!r} is not allowed: an integer "
                f"in [{lo}, {hi}] (signed-distance grid points along the longest "
                f"side; the sampling costs {MESH_RESOLUTION_COST})"
            )
        self.resolution = int(self.resolution)
        self._unit_mesh()  # load and check now: a bad file fails at construction

    def _source(self) -> tuple:
        return (self.path, None if self.path is not None else self.primitive)

    def _unit_mesh(self):
        """The mesh in mesh units (cached per path / primitive)."""
        src = self._source()
        if self._unit is not None and self._unit[0] == src:
            return self._unit[1]
        if self.path is not None:
            import trimesh

            file = _resolve_mesh_path(self.path)
            size = file.stat().st_size
            if size > MAX_MESH_BYTES:
                raise ValueError(
                    f"path = {self.path!r} is not allowed: {str(file)!r} is "
                    f"{size:,} bytes, at most {MAX_MESH_BYTES:,} (MAX_MESH_BYTES)"
                )
            try:
                m = trimesh.load(str(file), force="mesh")
            except Exception as e:  # trimesh raises many kinds on unreadable files
                raise ValueError(
                    f"path = {self.path!r} is not allowed: trimesh cannot load "
                    f"it as a triangle mesh ({type(e).__name__}: {e})"
                ) from e
            faces = len(getattr(m, "faces", ()))
            if faces > MAX_MESH_FACES:
                raise ValueError(
                    f"path = {self.path!r} is not allowed: the mesh in {str(file)!r} has "
                    f"{faces:,} faces, at most {MAX_MESH_FACES:,} (sampling its signed distance "
                    "takes ~15 s at 81,920 faces and ~25 s at 327,680, and the browser draws "
                    "every face): simplify it, e.g. trimesh's simplify_quadric_decimation"
                )
            try:
                check_watertight(m, name=file.name)
            except ValueError as e:
                raise ValueError(f"path = {self.path!r} is not allowed: {e}") from None
        else:
            m = _primitive_mesh(self.primitive)
        self._unit = (src, m)
        return m

    def pack(self):
        key = (self._source(), self.center, self.scale, self.resolution)
        if self._packed is None or self._packed[0] != key:
            origin, h, coeffs = sdf_spline_grid(self._unit_mesh(), resolution=self.resolution)
            # the signed distance (and its spline, linear in the samples) scales with the
            # mesh and moves with it
            grid = np.ascontiguousarray(coeffs * self.scale)
            sp = np.zeros(SP_SIZE)
            pack_mesh_sdf(sp, np.asarray(self.center) + self.scale * origin, self.scale * h, grid)
            self._packed = (key, sp, grid)
        _, sp, grid = self._packed
        return KIND_MESH, sp.copy(), grid

    @property
    def spacing(self) -> float:
        """Grid step of the sampled signed distance [m]."""
        return float(self.pack()[1][SP_MESH + 3])

    def mesh(self):
        m = self._unit_mesh().copy()
        m.apply_scale(self.scale)
        m.apply_translation(self.center)
        return m
