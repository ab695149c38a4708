"""The lab's 3-D view: the PHANToM, the constraint surface, forces, desired path and trail.

This module only draws. :class:`LabScene` owns the viser scene nodes (server-global, so every
tab sees the same lab) and is fed copies of the simulation's latest row and log window by the
lab's drawing loop (``app.server.Lab``); it never touches the engine.

World frame of :mod:`haptic_model.device` (origin at the shoulder, z up, metres), which is also
viser's frame (``+z`` up).
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from haptic_model.config import LabConfig
from haptic_model.controllers import PHASE_A, PHASE_C
from haptic_model.device import URDF_JOINTS, Phantom
from haptic_model.resources import urdf_path

if TYPE_CHECKING:
    from viser import MeshHandle

# colours (RGB 0-255)
C_SURFACE = (150, 190, 225)
C_SURFACE_PRESSED = (235, 150, 120)
C_FR = (220, 40, 40)  # contact force f_r
C_FD = (40, 170, 60)  # desired force f_d
C_FT = (240, 160, 20)  # friction f_T
C_TRAIL = (30, 90, 220)
C_PATH = (60, 160, 80)
C_XD = (40, 170, 60)
C_LOCAL = (160, 60, 200)

Q_TOL = 1e-6  # joint angle change below which the pose is not re-sent [rad] (0.2 µm)
POS_TOL = 1e-6  # marker / arrow change below which it is not re-sent [m]
DENT_TOL = 1e-6  # dent (contact point, depth) change below which it is not re-sent [m]
TRAIL_POINTS = 200  # points of the drawn trail (the log window is decimated to this)
DEFORM_SIGMA = 0.012  # falloff radius of the displayed dent [m]
ARROW_OFFSET = 0.005  # f_r and f_d are drawn this far either side of the stylus [m]


@dataclass
class DisplayOptions:
    """What the drawing loop shows (set from the GUI's Display folder)."""

    show_fr: bool = True
    show_fd: bool = True
    show_fT: bool = True
    show_trail: bool = True
    show_path: bool = True
    force_scale: float = 100.0  # [N per metre of arrow]
    trail_seconds: float = 3.0  # [s]
    deform_gain: float = 1.0  # exaggeration of the displayed dent [-]


def surface_display_mesh(surface):
    """A trimesh of ``surface`` fine enough to show a dent (plane/wavy get more divisions)."""
    try:
        return surface.mesh(divisions=60)
    except TypeError:
        return surface.mesh()


def dent(
    vertices: np.ndarray,
    normals: np.ndarray,
    contact: np.ndarray,
    depth: float,
    sigma: float = DEFORM_SIGMA,
) -> np.ndarray:
    """Vertices pushed along -normal by ``depth`` at ``contact`` with a Gaussian falloff.

    Args:
        vertices: (V, 3) undeformed vertices [m].
        normals: (V, 3) unit outward normals.
        contact: (3,) the point of the surface under the tip [m].
        depth: penetration depth -phi (> 0 dents) [m].
        sigma: falloff radius [m].
    """
    if depth <= 0.0:
        return vertices
    d2 = np.sum((vertices - contact) ** 2, axis=1)
    w = np.exp(-0.5 * d2 / (sigma * sigma))
    return vertices - (depth * w)[:, None] * normals


def desired_path(cfg: LabConfig, samples: int = 600) -> np.ndarray | None:
    """The planned X_d(t) over the run's duration (None when it is only known live).

    For ``external`` references and the guided configuration the reference comes from the
    local station at run time: the logged x_d is drawn instead.
    """
    from haptic_model.simulation import project_on_surface
    from haptic_model.trajectories import desired

    tr = cfg.trajectory
    if tr.kind == "external" or cfg.guided.enabled:
        return None
    tp, table = tr.pack(cfg.resolved_base())
    ext = np.zeros(7)
    surf = cfg.surface.build(cfg.resolved_base())
    kind, sp, grid = surf.pack()
    dur = cfg.sim.duration
    if tr.kind == "paper" and tr.omega > 0:
        dur = min(dur, 2 * math.pi / tr.omega)  # one lap of the circle is enough
    pts = []
    for t in np.linspace(0.0, dur, samples):
        x = desired(tp, table, ext, float(t))[:3]
        if tr.on_surface:
            x = project_on_surface(kind, sp, grid, *x, 0.0, 0.0, 0.0)[:3]
        pts.append(x)
    return np.asarray(pts, float)


def polyline_segments(points: np.ndarray, max_points: int = 400) -> np.ndarray:
    """(N, 3) points -> (N-1, 2, 3) segments, decimated to about ``max_points`` points."""
    pts = np.asarray(points, float)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(pts) > max_points:
        pts = pts[:: int(math.ceil(len(pts) / max_points))]
    if len(pts) < 2:
        return np.zeros((1, 2, 3), np.float32)
    return np.stack([pts[:-1], pts[1:]], axis=1).astype(np.float32)


def arrow_from(origin: np.ndarray, vec: np.ndarray) -> np.ndarray:
    return np.array([[origin, origin + vec]], np.float32)


def _quat_mul(a, b) -> tuple[float, float, float, float]:
    """Hamilton product of unit quaternions ``a`` ⊗ ``b`` (w, x, y, z): rotation a after b."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


class UrdfPoser:
    """Poses the joint frames of a ``viser.extras.ViserUrdf`` from its actuated joint values,
    sending only the frames that moved.

    Each joint frame's pose relative to its parent is the URDF's joint transform: the origin,
    then a rotation by the joint value about the axis (revolute, continuous) or a slide along
    it (prismatic); a mimic joint's value is ``multiplier * value + offset`` of the joint it
    mimics; a fixed joint is its origin. The same transforms as ``ViserUrdf.update_cfg``
    (yourdfpy's scene graph), which recomputes and re-sends every frame (position and
    orientation) at every call; here a revolute frame whose value is unchanged sends nothing,
    one that moved sends its orientation only (its position is its origin's), a fixed frame
    is sent once. Falls back to ``update_cfg`` when the ViserUrdf does not expose its joints
    (another viser version).

    Args:
        vurdf: the ViserUrdf, built; its joint frames are posed by :meth:`pose` from then on.
    """

    def __init__(self, vurdf):
        self.vurdf = vurdf
        self.frames_sent = 0  # frame updates sent so far (position or orientation)
        self._items: list[list] | None = None
        try:
            joints, frames = vurdf._joint_map_values, vurdf._joint_frames
            urdf, scale = vurdf._urdf, float(vurdf._scale)
            names = list(urdf.actuated_joint_names)
        except AttributeError:
            return
        from viser import transforms as tf

        items = []
        for joint, frame in zip(joints, frames):
            origin = np.eye(4) if joint.origin is None else np.asarray(joint.origin, float)
            q0 = tuple(float(v) for v in tf.SO3.from_matrix(origin[:3, :3]).wxyz)
            p0 = origin[:3, 3] * scale
            kind = joint.type if joint.type in ("revolute", "continuous", "prismatic") else "fixed"
            axis = np.asarray(joint.axis if joint.axis is not None else (1.0, 0.0, 0.0), float)
            axis = axis / np.linalg.norm(axis)
            src, mult, off = None, 1.0, 0.0  # the value: mult * cfg[src] + off
            if joint.mimic is not None:
                mult, off = float(joint.mimic.multiplier), float(joint.mimic.offset)
                src = names.index(joint.mimic.joint) if joint.mimic.joint in names else None
            elif kind != "fixed":
                src = names.index(joint.name)
            slide = origin[:3, :3] @ axis * scale  # a prismatic joint's motion per unit
            # [kind, frame, origin wxyz, origin position, axis, slide, source, mult, offset,
            #  the value last sent (None: nothing sent yet)]
            items.append([kind, frame, q0, p0, axis, slide, src, mult, off, None])
        self._items = items

    def pose(self, cfg) -> None:
        """Pose the frames at the actuated joint values ``cfg`` (in the URDF's order)."""
        if self._items is None:
            self.vurdf.update_cfg(np.asarray(cfg, float))
            return
        for item in self._items:
            kind, frame, q0, p0, axis, slide, src, mult, off, last = item
            if kind == "fixed":
                if last is None:
                    frame.wxyz, frame.position = q0, tuple(p0)
                    item[9] = 0.0
                    self.frames_sent += 1
                continue
            v = (float(cfg[src]) if src is not None else 0.0) * mult + off
            if v == last:
                continue
            if kind == "prismatic":
                if last is None:
                    frame.wxyz = q0
                frame.position = tuple(p0 + slide * v)
            else:
                h = 0.5 * v
                sh = math.sin(h)
                frame.wxyz = _quat_mul(q0, (math.cos(h), sh * axis[0], sh * axis[1], sh * axis[2]))
                if last is None:
                    frame.position = tuple(p0)
            item[9] = v
            self.frames_sent += 1


class LabScene:
    """Scene nodes of the lab, created once; :meth:`update` moves them."""

    def __init__(self, server, cfg: LabConfig):
        from viser.extras import ViserUrdf

        self.server = server
        self.scene = server.scene
        self.options = DisplayOptions()
        self.frames = 0  # number of update() calls (the drawing loop's frame count)
        self._sent: dict[str, np.ndarray] = {}  # what each node last got (under lock)
        self.lock = threading.Lock()  # guards the nodes, device and surface (drawing loop,
        # job worker's set_config); options are plain fields set by the Display callbacks
        server.initial_camera.fov = math.radians(45.0)
        server.initial_camera.near = 0.005
        server.initial_camera.position = (0.56, -0.44, 0.14)
        server.initial_camera.look_at = (0.12, 0.04, -0.10)
        self.scene.add_grid(
            "/floor",
            width=0.5,
            height=0.5,
            cell_size=0.02,
            section_size=0.1,
            position=(0.08, 0.0, -0.207),
        )
        self.phantom_frame = self.scene.add_frame("/phantom", show_axes=False)
        self.urdf = ViserUrdf(server, urdf_or_path=urdf_path(), root_node_name="/phantom")
        self.poser = UrdfPoser(self.urdf)  # sends only the link frames that moved
        self.device = Phantom(cfg.device)
        # forces, markers, lines
        kw = dict(shaft_radius=0.0012, head_radius=0.0035, head_length=0.008)
        self.arrow_fr = self.scene.add_arrows("/forces/f_r", np.zeros((1, 2, 3)), C_FR, **kw)
        self.arrow_fd = self.scene.add_arrows(
            "/forces/f_d",
            np.zeros((1, 2, 3)),
            C_FD,
            shaft_radius=0.0007,
            head_radius=0.0025,
            head_length=0.006,
        )
        self.arrow_fT = self.scene.add_arrows("/forces/f_T", np.zeros((1, 2, 3)), C_FT, **kw)
        self.xd_marker = self.scene.add_icosphere(
            "/markers/x_d", radius=0.0025, color=C_XD, subdivisions=2
        )
        self.local_marker = self.scene.add_icosphere(
            "/markers/x_local", radius=0.003, color=C_LOCAL, subdivisions=2, visible=False
        )
        self.trail = self.scene.add_line_segments(
            "/lines/trail", np.zeros((1, 2, 3)), C_TRAIL, thickness=2.5, thickness_units="screen"
        )
        self.path = self.scene.add_line_segments(
            "/lines/desired_path",
            np.zeros((1, 2, 3)),
            C_PATH,
            thickness=1.5,
            thickness_units="screen",
        )
        self.path_static = False  # True: the path is planned from the config, not logged
        self.surface_handle: MeshHandle | None = None  # installed by set_config, just below
        self.set_config(cfg)
        self.pose(self._q_home(cfg))

    # ------------------------------------------------------------------ config
    def _q_home(self, cfg: LabConfig) -> np.ndarray:
        try:
            from haptic_model.simulation import initial_state

            return initial_state(cfg, cfg.surface.build(cfg.resolved_base()), self.device)
        except Exception:
            return np.zeros(3)

    def set_config(self, cfg: LabConfig, surface_changed: bool = True) -> None:
        """A new configuration: rebuild the surface mesh (if its shape changed) and the path.

        May take a while for mesh surfaces: call it from a worker, never from a GUI callback.
        The mesh is built first, then swapped in under the drawing lock.
        """
        device = Phantom(cfg.device)
        built = self._surface_data(cfg) if surface_changed or self.surface_handle is None else None
        path = desired_path(cfg)
        with self.lock:
            self.device = device
            if built is not None:
                self._install_surface(*built)
            self.path_static = path is not None
            self._sent.pop("path_t", None)
            if path is not None:
                self.path.points = polyline_segments(path)

    @staticmethod
    def _surface_data(cfg: LabConfig):
        surface = cfg.surface.build(cfg.resolved_base())
        mesh = surface_display_mesh(surface)
        verts = np.asarray(mesh.vertices, float)
        faces = np.asarray(mesh.faces, np.uint32)
        if len(verts) < 20000:
            normals = np.array([surface.gradient(v) for v in verts])
        else:
            normals = np.asarray(mesh.vertex_normals, float)
        n = np.linalg.norm(normals, axis=1, keepdims=True)
        return surface, verts, faces, normals / np.where(n > 1e-12, n, 1.0)

    def _install_surface(self, surface, verts, faces, normals) -> None:
        self.surface, self.base_vertices, self.faces, self.normals = (
            surface,
            verts,
            faces,
            normals,
        )
        self._dented = False
        self._sent.pop("dent", None)
        if self.surface_handle is not None:
            self.surface_handle.remove()
        self.surface_handle = self.scene.add_mesh_simple(
            "/surface",
            verts,
            faces,
            color=C_SURFACE,
            side="double",
            opacity=0.9,
            flat_shading=False,
            cast_shadow=False,
        )

    # ------------------------------------------------------------------ drawing
    def pose(self, q) -> None:
        vals = self.device.urdf_joint_values(q)
        self.poser.pose([vals[name] for name in URDF_JOINTS])

    def update(self, row: dict, trail: dict | None = None, *, trail_due: bool = True) -> None:
        """Draw one frame from ONE logged row (and, for the trail, the window ending at it).

        Everything the frame changes (device pose, f_r / f_d / f_T arrows, x_d and local
        markers, dent, trail, live path) is sent in one ``server.atomic()`` block, so a browser
        applies it as one batch: the arrows start at the stylus drawn in the same frame. Only
        what changed is sent (a paused lab sends nothing). ``trail_due`` False keeps the trail
        and live path as they are (the drawing loop refreshes them at a lower rate).
        """
        with self.lock, self.server.atomic():
            self._update(row, trail, trail_due)

    def _changed(self, key: str, value, tol: float = 0.0) -> bool:
        """True (and remember ``value``) when it differs from what was last sent for
        ``key`` by more than ``tol`` in any component."""
        v = np.asarray(value, float)
        old = self._sent.get(key)
        if old is not None and old.shape == v.shape:
            if (
                np.array_equal(old, v)
                if tol == 0.0
                else float(np.max(np.abs(old - v), initial=0.0)) <= tol
            ):
                return False
        self._sent[key] = v.copy()
        return True

    def _set_visible(self, handle, visible: bool) -> None:
        if handle.visible != bool(visible):
            handle.visible = bool(visible)

    def _update(self, row: dict, trail: dict | None, trail_due: bool = True) -> None:
        self.frames += 1
        if not row or "x" not in row or not math.isfinite(row.get("x", math.nan)):
            if row and "q_now" in row and self._changed("q", row["q_now"], Q_TOL):
                self.pose(row["q_now"])
            return
        opt = self.options
        q = np.array([row["q1"], row["q2"], row["q3"]])
        x = np.array([row["x"], row["y"], row["z"]])
        xd = np.array([row["x_d"], row["y_d"], row["z_d"]])
        if self._changed("q", q, Q_TOL):
            self.pose(q)
        if self._changed("x_d", xd, POS_TOL):
            self.xd_marker.position = tuple(xd)
        xl = np.array(
            [row.get("x_l", math.nan), row.get("y_l", math.nan), row.get("z_l", math.nan)]
        )
        if np.all(np.isfinite(xl)):
            if self._changed("x_l", xl, POS_TOL):
                self.local_marker.position = tuple(xl)
            self._set_visible(self.local_marker, True)
        else:
            self._set_visible(self.local_marker, False)
        # normal and tangential velocity at the tip
        g = self.surface.gradient(x)
        gn = float(np.linalg.norm(g))
        n = g / gn if gn > 1e-12 else np.array([0.0, 0.0, 1.0])
        s = 1.0 / max(opt.force_scale, 1e-9)  # metres per newton
        side = self._beside_link(q, x, n) * ARROW_OFFSET  # f_r, f_d drawn either side of it
        self._set_arrow(self.arrow_fr, opt.show_fr, x + side, n * row["f_r"] * s)
        self._set_arrow(self.arrow_fd, opt.show_fd, x - side, n * row["f_d"] * s)
        v = np.array([row["xdot"], row["ydot"], row["zdot"]])
        vt = v - (v @ n) * n
        vtn = float(np.linalg.norm(vt))
        fT = abs(row.get("f_T", 0.0))
        if vtn > 1e-6 and fT > 0.0:
            self._set_arrow(self.arrow_fT, opt.show_fT, x, -vt / vtn * fT * s)
        else:
            self._set_arrow(self.arrow_fT, False, x, np.zeros(3))
        self._draw_dent(row, x, n)
        # trail and (live) desired path: from the window that ends at this row
        if trail_due and trail is not None and len(trail.get("t", ())) > 1:
            if opt.show_trail and self._changed("trail_t", [trail["t"][-1], len(trail["t"])]):
                self.trail.points = polyline_segments(
                    np.column_stack([trail["x"], trail["y"], trail["z"]]), TRAIL_POINTS
                )
            if (
                not self.path_static
                and opt.show_path
                and self._changed("path_t", [trail["t"][-1], len(trail["t"])])
            ):
                self.path.points = polyline_segments(
                    np.column_stack([trail["x_d"], trail["y_d"], trail["z_d"]]), TRAIL_POINTS
                )
        self._set_visible(self.trail, opt.show_trail)
        self._set_visible(self.path, opt.show_path)

    def _draw_dent(self, row: dict, x: np.ndarray, n: np.ndarray) -> None:
        """Dent and recolour the surface in phase c only (the logged ``phase`` column is 2:
        φ < −ε), by the depth the contact model gives (−φ; the compliant model's real f/k
        depth, ≈ 0 for the constrained one). In phases a and b the surface is undeformed and
        keeps its colour, however φ wanders around 0."""
        handle = self.surface_handle
        assert handle is not None  # installed by set_config (called from __init__)
        phi = row.get("phi", math.nan)
        in_c = int(row.get("phase", PHASE_A)) == PHASE_C and math.isfinite(phi)
        if in_c:
            depth = max(-phi, 0.0) * max(self.options.deform_gain, 0.0)
            contact = x - phi * n  # the surface point above the tip
            if (
                self._changed("dent", np.concatenate([contact, [depth]]), DENT_TOL)
                or not self._dented
            ):
                dented = dent(self.base_vertices, self.normals, contact, depth)
                handle.vertices = dented.astype(np.float32)
            if not self._dented:
                handle.color = C_SURFACE_PRESSED
            self._dented = True
        elif self._dented:
            handle.vertices = self.base_vertices.astype(np.float32)
            handle.color = C_SURFACE
            self._sent.pop("dent", None)
            self._dented = False

    def _beside_link(self, q, x, n) -> np.ndarray:
        """Unit tangent to the surface, perpendicular to the distal link (which runs from the
        tip to the elbow): normal forces drawn off it along this are not hidden by the link."""
        l1 = self.device.params.l1
        elbow = np.array(
            [
                math.cos(q[0]) * l1 * math.cos(q[1]),
                math.sin(q[0]) * l1 * math.cos(q[1]),
                l1 * math.sin(q[1]),
            ]
        )
        d = elbow - x
        d_t = d - (d @ n) * n
        side = np.cross(n, d_t)
        norm = float(np.linalg.norm(side))
        return side / norm if norm > 1e-9 else _tangent(n)

    def _set_arrow(self, handle, show: bool, origin: np.ndarray, vec: np.ndarray) -> None:
        visible = bool(show) and float(np.linalg.norm(vec)) > 1e-4
        if visible:
            pts = arrow_from(origin, vec)
            if self._changed(handle.name, pts, POS_TOL):
                handle.points = pts
        self._set_visible(handle, visible)


def _tangent(n: np.ndarray) -> np.ndarray:
    """A unit vector orthogonal to n (to draw f_d beside f_r)."""
    a = np.cross(n, [0.0, 1.0, 0.0])
    if np.linalg.norm(a) < 1e-6:
        a = np.cross(n, [1.0, 0.0, 0.0])
    return a / np.linalg.norm(a)
