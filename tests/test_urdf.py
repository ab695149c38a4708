"""assets/phantom.urdf agrees with haptic_model/device.py and renders in viser."""

from __future__ import annotations

import importlib.util
import math

import numpy as np
import pytest
import yourdfpy

from haptic_model.device import URDF_JOINTS, DeviceParams, Phantom
from haptic_model.resources import assets_dir, urdf_path

N_RANDOM = 100
SEED = 20240611

# URDF link -> DeviceParams mass attribute; the turret ("base" body) mass is a declared placeholder.
MODEL_LINK_MASS = {
    "proximal_link": "m_be",
    "crank_link": "m_dr",
    "coupler_link": "m_c",
    "distal_link": "m_a",
}
BASE_MASS_LINKS = {"turret"}


@pytest.fixture(scope="module")
def urdf() -> yourdfpy.URDF:
    return yourdfpy.URDF.load(str(urdf_path()))


@pytest.fixture(scope="module")
def dev() -> Phantom:
    return Phantom()


def random_configurations(dev: Phantom, n: int = N_RANDOM, seed: int = SEED) -> np.ndarray:
    lo, hi = dev.joint_limits
    return np.random.default_rng(seed).uniform(lo, hi, size=(n, 3))


def pose(urdf: yourdfpy.URDF, dev: Phantom, q) -> None:
    urdf.update_cfg(dev.urdf_joint_values(q))


def point_in_base(urdf: yourdfpy.URDF, link: str, local=(0.0, 0.0, 0.0)) -> np.ndarray:
    T = urdf.get_transform(link, "base_link")
    return T[:3, :3] @ np.asarray(local, float) + T[:3, 3]


# ----------------------------------------------------------------------------- loading


def test_yourdfpy_loads_the_urdf_from_resources_path(urdf):
    assert urdf_path().is_file()
    assert urdf.base_link == "base_link"
    assert urdf.validate()
    assert tuple(urdf.actuated_joint_names) == URDF_JOINTS == ("yaw", "shoulder", "elbow")
    assert {
        "turret",
        "proximal_link",
        "distal_link",
        "crank_link",
        "coupler_link",
        "stylus_tip",
    } <= set(urdf.link_map)


def test_urdf_uses_only_primitive_geometry_with_coloured_materials(urdf):
    colours = {m.name: m.color for m in urdf.robot.materials}
    n_visuals = 0
    for link in urdf.robot.links:
        for visual in link.visuals:
            n_visuals += 1
            g = visual.geometry
            assert g.mesh is None, f"{link.name} uses a mesh file"
            assert sum(x is not None for x in (g.box, g.cylinder, g.sphere)) == 1
            mat = visual.material
            assert mat is not None, f"visual {visual.name} of {link.name} has no material"
            rgba = mat.color if mat.color is not None else colours.get(mat.name)
            assert rgba is not None and rgba.rgba.shape == (4,)
    assert n_visuals >= 10
    for name in (
        "base_link",
        "turret",
        "proximal_link",
        "distal_link",
        "crank_link",
        "coupler_link",
        "stylus_tip",
    ):
        assert urdf.link_map[name].visuals, f"{name} has no visual"


def test_urdf_text_says_inertias_are_estimates_from_device_py():
    text = urdf_path().read_text()
    assert "ESTIMATES" in text and "haptic_model/device.py" in text


def test_base_plate_sits_below_the_shoulder(urdf):
    plate = next(v for v in urdf.link_map["base_link"].visuals if v.geometry.box is not None)
    assert plate.origin[2, 3] == pytest.approx(-0.20, abs=0.02)


def test_committed_urdf_is_what_make_urdf_writes():
    script = assets_dir() / "make_urdf.py"
    if not script.is_file():
        pytest.skip("assets/make_urdf.py not shipped here")
    spec = importlib.util.spec_from_file_location("_make_phantom_urdf", script)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.urdf_text() == urdf_path().read_text(), "run python assets/make_urdf.py"


# ----------------------------------------------------------------------------- kinematics


def test_stylus_tip_is_at_l1_0_minus_l2_at_zero_configuration(urdf, dev):
    p = dev.params
    pose(urdf, dev, [0.0, 0.0, 0.0])
    assert dev.urdf_joint_values([0, 0, 0])["elbow"] == pytest.approx(-math.pi / 2)
    np.testing.assert_allclose(point_in_base(urdf, "stylus_tip"), [p.l1, 0.0, -p.l2], atol=1e-12)
    # the distal link hangs straight down
    R = urdf.get_transform("distal_link", "base_link")[:3, :3]
    np.testing.assert_allclose(R[:, 0], [0.0, 0.0, -1.0], atol=1e-12)


def test_stylus_tip_matches_forward_kinematics_at_100_random_configurations(urdf, dev):
    worst = 0.0
    for q in random_configurations(dev):
        pose(urdf, dev, q)
        tip = urdf.get_transform("stylus_tip", "base_link")[:3, 3]
        worst = max(worst, float(np.max(np.abs(tip - dev.forward_kinematics(q)))))
    assert worst < 1e-9


def test_positive_shoulder_lifts_and_positive_yaw_turns_left(urdf, dev):
    p = dev.params
    pose(urdf, dev, [0.0, 0.5, 0.0])
    elbow = point_in_base(urdf, "distal_link")
    np.testing.assert_allclose(elbow, [p.l1 * math.cos(0.5), 0, p.l1 * math.sin(0.5)], atol=1e-12)
    pose(urdf, dev, [0.5, 0.0, 0.0])
    elbow = point_in_base(urdf, "distal_link")
    np.testing.assert_allclose(elbow, [p.l1 * math.cos(0.5), p.l1 * math.sin(0.5), 0], atol=1e-12)


def test_parallelogram_closes_and_stays_parallel(urdf, dev):
    p = dev.params
    for q in random_configurations(dev, n=30, seed=SEED + 1):
        pose(urdf, dev, q)
        Rp = urdf.get_transform("proximal_link", "base_link")[:3, :3]
        Rd = urdf.get_transform("distal_link", "base_link")[:3, :3]
        Rk = urdf.get_transform("crank_link", "base_link")[:3, :3]
        Rc = urdf.get_transform("coupler_link", "base_link")[:3, :3]
        np.testing.assert_allclose(Rk, Rd, atol=1e-12)  # crank parallel to the distal link
        np.testing.assert_allclose(Rc, Rp, atol=1e-12)  # coupler parallel to the proximal link
        # the crank pivots on the shoulder; the coupler's far end is on the distal link, l3 from
        # the elbow
        np.testing.assert_allclose(point_in_base(urdf, "crank_link"), 0.0, atol=1e-12)
        np.testing.assert_allclose(
            point_in_base(urdf, "coupler_link", (p.l1, 0, 0)),
            point_in_base(urdf, "distal_link", (p.l3, 0, 0)),
            atol=1e-12,
        )
        # distal direction is (sin q3, 0, -cos q3) in the yawed frame: q3 is absolute
        d = np.array(
            [math.sin(q[2]) * math.cos(q[0]), math.sin(q[2]) * math.sin(q[0]), -math.cos(q[2])]
        )
        np.testing.assert_allclose(Rd[:, 0], d, atol=1e-12)


def test_link_lengths_match_l1_l2_l3(urdf, dev):
    p = dev.params
    j = urdf.joint_map
    assert j["elbow"].parent == "proximal_link" and j["elbow"].child == "distal_link"
    np.testing.assert_allclose(j["elbow"].origin[:3, 3], [p.l1, 0, 0], atol=0)
    np.testing.assert_allclose(j["tip"].origin[:3, 3], [p.l2, 0, 0], atol=0)
    np.testing.assert_allclose(j["coupler"].origin[:3, 3], [p.l3, 0, 0], atol=0)
    assert j["tip"].type == "fixed" and j["tip"].child == "stylus_tip"
    for name in ("yaw", "shoulder", "crank"):
        np.testing.assert_allclose(j[name].origin, np.eye(4), atol=0)
    np.testing.assert_allclose(j["yaw"].axis, [0, 0, 1])
    for name in ("shoulder", "elbow", "crank", "coupler"):
        np.testing.assert_allclose(j[name].axis, [0, -1, 0])


def test_joint_limits_match_device_params_and_elbow_covers_the_limit_box(urdf, dev):
    lo, hi = dev.joint_limits
    j = urdf.joint_map
    for i, name in enumerate(("yaw", "shoulder")):
        assert (j[name].limit.lower, j[name].limit.upper) == (lo[i], hi[i])
    e = j["elbow"].limit
    corners = [
        dev.urdf_joint_values([0.0, q2, q3])["elbow"]
        for q2 in (lo[1], hi[1])
        for q3 in (lo[2], hi[2])
    ]
    assert e.lower <= min(corners) and max(corners) <= e.upper
    assert e.upper - e.lower < (max(corners) - min(corners)) + 1e-3  # and not much more
    # the mimic joints follow the elbow within their own limits
    assert j["crank"].mimic.joint == "elbow" and j["crank"].mimic.multiplier == 1.0
    assert j["coupler"].mimic.joint == "elbow" and j["coupler"].mimic.multiplier == -1.0
    assert (j["crank"].limit.lower, j["crank"].limit.upper) == (e.lower, e.upper)
    assert (j["coupler"].limit.lower, j["coupler"].limit.upper) == (-e.upper, -e.lower)


# ----------------------------------------------------------------------------- masses, inertias


def test_masses_are_the_model_masses_plus_only_the_declared_base_mass(urdf):
    p = DeviceParams()
    massive = {
        link.name: link.inertial.mass
        for link in urdf.robot.links
        if link.inertial is not None and link.inertial.mass
    }
    for link, attr in MODEL_LINK_MASS.items():
        assert massive[link] == getattr(p, attr), link
    assert set(massive) == set(MODEL_LINK_MASS) | BASE_MASS_LINKS
    base_mass = sum(massive[name] for name in BASE_MASS_LINKS)
    model_mass = p.m_a + p.m_c + p.m_be + p.m_dr
    assert sum(massive[name] for name in MODEL_LINK_MASS) == pytest.approx(model_mass, abs=1e-15)
    assert sum(massive.values()) == pytest.approx(model_mass + base_mass, abs=1e-15)
    # the base (turret) mass sits on the yaw axis at the shoulder: it cannot change G(q)
    np.testing.assert_allclose(urdf.link_map["turret"].inertial.origin[:3, 3], 0.0, atol=0)


def test_centres_of_mass_match_l4_l5_and_the_rod_midpoints(urdf):
    p = DeviceParams()
    com = {name: urdf.link_map[name].inertial.origin[:3, 3] for name in MODEL_LINK_MASS}
    np.testing.assert_allclose(com["proximal_link"], [-p.l4, 0, 0], atol=0)  # behind shoulder
    np.testing.assert_allclose(com["crank_link"], [-p.l5, 0, 0], atol=0)  # opposite distal
    np.testing.assert_allclose(com["distal_link"], [p.l2 / 2, 0, 0], atol=0)
    np.testing.assert_allclose(com["coupler_link"], [p.l1 / 2, 0, 0], atol=0)


def _inertial_frames(urdf: yourdfpy.URDF):
    """(mass, centre of mass in base_link, rotation of the inertia frame, inertia) per link."""
    out = []
    for link in urdf.robot.links:
        if link.inertial is None or not link.inertial.mass:
            continue
        T = urdf.get_transform(link.name, "base_link") @ link.inertial.origin
        out.append((link.inertial.mass, T[:3, 3].copy(), T[:3, :3].copy(), link.inertial.inertia))
    return out


def _urdf_mass_matrix(urdf, dev, q, h=1e-6) -> np.ndarray:
    """Rigid-body M(q) of the URDF's inertials, moved by the closed parallelogram (mimic joints)."""
    q = np.asarray(q, float)
    pose(urdf, dev, q)
    base = _inertial_frames(urdf)
    jv = [np.zeros((3, 3)) for _ in base]
    jw = [np.zeros((3, 3)) for _ in base]
    for i in range(3):
        dq = np.zeros(3)
        dq[i] = h
        pose(urdf, dev, q + dq)
        plus = _inertial_frames(urdf)
        pose(urdf, dev, q - dq)
        minus = _inertial_frames(urdf)
        for k, ((_, _, R0, _), (_, pp, Rp, _), (_, pm, Rm, _)) in enumerate(zip(base, plus, minus)):
            jv[k][:, i] = (pp - pm) / (2 * h)
            S = (Rp - Rm) / (2 * h) @ R0.T
            S = 0.5 * (S - S.T)
            jw[k][:, i] = (S[2, 1], S[0, 2], S[1, 0])
    M = np.zeros((3, 3))
    for (m, _, R, I), Jv, Jw in zip(base, jv, jw):
        M += m * Jv.T @ Jv + Jw.T @ (R @ I @ R.T) @ Jw
    return M


def test_urdf_inertials_reproduce_the_model_mass_matrix(urdf, dev):
    for q in random_configurations(dev, n=12, seed=SEED + 2):
        np.testing.assert_allclose(
            _urdf_mass_matrix(urdf, dev, q), dev.mass_matrix(q), rtol=1e-6, atol=1e-10
        )


def test_urdf_inertials_reproduce_the_model_potential_energy(urdf, dev):
    g = dev.params.g
    for q in random_configurations(dev, n=30, seed=SEED + 3):
        pose(urdf, dev, q)
        U = sum(m * g * c[2] for m, c, _, _ in _inertial_frames(urdf))
        assert U == pytest.approx(dev.potential_energy(q), abs=1e-12)


def test_inertia_tensors_are_the_device_estimates(urdf):
    p = DeviceParams()
    I = p.inertias()

    def diag(name):
        return np.diag(urdf.link_map[name].inertial.inertia)

    np.testing.assert_allclose(
        diag("distal_link"), [I["I_ayy"], I["I_axx"], I["I_azz"]], rtol=1e-15
    )
    np.testing.assert_allclose(
        diag("coupler_link"), [I["I_czz"], I["I_cxx"], I["I_cyy"]], rtol=1e-15
    )
    # bodies be and df: the model's values are about the shoulder axis (parallel-axis shift)
    d_be, d_df = p.m_be * p.l4**2, p.m_dr * p.l5**2
    np.testing.assert_allclose(
        diag("proximal_link") + [0, d_be, d_be], [I["I_bezz"], I["I_bexx"], I["I_beyy"]], rtol=1e-12
    )
    np.testing.assert_allclose(
        diag("crank_link") + [0, d_df, d_df], [I["I_dfyy"], I["I_dfxx"], I["I_dfzz"]], rtol=1e-12
    )
    assert diag("turret")[2] == I["I_baseyy"]
    for link in urdf.robot.links:
        if link.inertial is not None:
            J = link.inertial.inertia
            np.testing.assert_array_equal(J, J.T)
            assert np.all(np.linalg.eigvalsh(J) > 0), link.name


# ----------------------------------------------------------------------------- viser


@pytest.mark.timeout(120)
def test_viser_urdf_builds_the_scene_offline_and_poses_it(dev):
    import viser
    from viser.extras import ViserUrdf

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        vurdf = ViserUrdf(server, urdf_or_path=urdf_path(), root_node_name="/phantom")
        assert vurdf.get_actuated_joint_names() == URDF_JOINTS
        limits = vurdf.get_actuated_joint_limits()
        assert limits["shoulder"] == tuple(dev.joint_limits[i][1] for i in (0, 1))
        q = np.array([0.3, 0.4, 0.9])
        values = dev.urdf_joint_values(q)
        vurdf.update_cfg(np.array([values[name] for name in URDF_JOINTS]))
        vurdf.update_cfg(np.zeros(3))
    finally:
        server.stop()


def _rotation(wxyz) -> np.ndarray:
    w, x, y, z = (float(v) for v in wxyz)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


@pytest.mark.timeout(120)
def test_the_lab_poser_puts_every_link_frame_where_yourdfpy_puts_it(urdf, dev):
    """UrdfPoser (the lab's own joint transforms, mimic joints included) against yourdfpy's
    scene graph: every joint frame's pose relative to its parent, at random configurations."""
    import viser
    from viser.extras import ViserUrdf

    from haptic_lab.scene import UrdfPoser

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        vurdf = ViserUrdf(server, urdf_or_path=urdf_path(), root_node_name="/phantom")
        poser = UrdfPoser(vurdf)
        joints = list(urdf.joint_map.values())
        assert len(vurdf._joint_frames) == len(joints) == 6
        for q in random_configurations(dev, 20):
            values = dev.urdf_joint_values(q)
            poser.pose([values[name] for name in URDF_JOINTS])
            pose(urdf, dev, q)
            for joint, frame in zip(joints, vurdf._joint_frames):
                T = urdf.get_transform(joint.child, joint.parent)
                np.testing.assert_allclose(_rotation(frame.wxyz), T[:3, :3], atol=1e-12)
                np.testing.assert_allclose(frame.position, T[:3, 3], atol=1e-15)
    finally:
        server.stop()


@pytest.mark.timeout(120)
def test_the_lab_poser_sends_only_the_frames_that_moved(dev):
    """The same configuration again sends nothing; the elbow alone moves the elbow, crank and
    coupler frames (the parallelogram's mimic joints), not yaw's or the shoulder's."""
    import viser
    from viser.extras import ViserUrdf

    from haptic_lab.scene import UrdfPoser

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    counter = server._websock_server._broadcast_buffer

    try:
        vurdf = ViserUrdf(server, urdf_or_path=urdf_path(), root_node_name="/phantom")
        poser = UrdfPoser(vurdf)
        poser.pose([0.1, 0.2, -1.0])
        assert poser.frames_sent == 6  # the first pose: every frame
        n = counter.message_counter
        poser.pose([0.1, 0.2, -1.0])
        assert poser.frames_sent == 6 and counter.message_counter == n
        poser.pose([0.1, 0.2, -0.9])
        assert poser.frames_sent == 9
        assert counter.message_counter == n + 3  # three orientations, no position
    finally:
        server.stop()


# ------------------------------------------------------------------ what the poser sends viser


class _Recorder:
    """Stands in for one of ViserUrdf's joint frames: logs every pose the poser assigns it
    (``(link, "wxyz" | "position", values)``, before viser's own skip of unchanged values),
    then passes it on to the real frame. ``link`` is the frame's child link: the last part of
    its scene node name."""

    def __init__(self, frame, log: list) -> None:
        object.__setattr__(self, "_frame", frame)
        object.__setattr__(self, "_log", log)
        object.__setattr__(self, "node", frame.name)
        object.__setattr__(self, "link", frame.name.rsplit("/", 1)[-1])

    def __setattr__(self, key: str, value) -> None:
        self._log.append((self.link, key, tuple(float(v) for v in value)))
        setattr(self._frame, key, value)


@pytest.fixture
def recorded():
    """A UrdfPoser on a real (headless) ViserUrdf of the PHANToM whose joint frames log what
    they are sent: (poser, log, {link: its scene node name})."""
    import viser
    from viser.extras import ViserUrdf

    from haptic_lab.scene import UrdfPoser

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        vurdf = ViserUrdf(server, urdf_or_path=urdf_path(), root_node_name="/phantom")
        log: list = []
        vurdf._joint_frames = [_Recorder(f, log) for f in vurdf._joint_frames]
        nodes = {r.link: r.node for r in vurdf._joint_frames}
        yield UrdfPoser(vurdf), log, nodes
    finally:
        server.stop()


def _latest(log: list) -> dict[str, dict[str, tuple]]:
    """Link -> {"wxyz": ..., "position": ...}: the last value of each sent so far."""
    out: dict[str, dict[str, tuple]] = {}
    for link, key, value in log:
        out.setdefault(link, {})[key] = value
    return out


def _from_wxyz(wxyz) -> np.ndarray:
    """Rotation matrix of a quaternion read as (w, x, y, z), by scipy (which takes x, y, z, w:
    the reordering is spelt out, so it holds on every scipy the package allows)."""
    from scipy.spatial.transform import Rotation

    w, x, y, z = wxyz
    return Rotation.from_quat([x, y, z, w]).as_matrix()


def _joint_values(dev: Phantom, q) -> dict[str, float]:
    values = dev.urdf_joint_values(q)
    return {name: values[name] for name in URDF_JOINTS}


def _relative_transforms(urdf: yourdfpy.URDF, values: dict[str, float]) -> dict[str, np.ndarray]:
    """yourdfpy's transform of each joint's child link in its parent link at ``values``."""
    urdf.update_cfg(values)
    return {j.child: urdf.get_transform(j.child, j.parent) for j in urdf.joint_map.values()}


# every URDF joint turned (yaw 0.4, shoulder 0.3, elbow -0.97 rad; the crank and the coupler
# mimic the elbow): an xyzw quaternion or an inverted (transposed) rotation cannot match
Q_ALL_TURNED = np.array([0.4, 0.3, 0.9])


@pytest.mark.timeout(120)
def test_the_poser_sends_unit_wxyz_quaternions_that_put_every_link_where_yourdfpy_does(
    urdf, dev, recorded
):
    """The orientations sent are wxyz quaternions of each joint's rotation (not its inverse):
    rebuilt by scipy they give yourdfpy's joint transforms at the same joint values, and chained
    along the scene nodes, each link's transform in base_link (forward kinematics)."""
    poser, log, nodes = recorded
    values = _joint_values(dev, Q_ALL_TURNED)
    expected = _relative_transforms(urdf, values)
    moving = [j.child for j in urdf.joint_map.values() if j.type != "fixed"]
    assert len(moving) == 5
    for link in moving:  # every moving joint's rotation is far from the identity
        assert np.trace(expected[link][:3, :3]) < 3.0 - 0.05, link
    poser.pose([values[n] for n in URDF_JOINTS])
    sent = _latest(log)
    assert set(sent) == set(expected) == set(nodes)
    for link, T in expected.items():
        wxyz = sent[link]["wxyz"]
        # unit: the browser applies it without normalising
        assert math.isclose(float(np.linalg.norm(wxyz)), 1.0, abs_tol=1e-12), link
        np.testing.assert_allclose(_from_wxyz(wxyz), T[:3, :3], atol=1e-12, err_msg=link)
        np.testing.assert_allclose(sent[link]["position"], T[:3, 3], atol=1e-15, err_msg=link)
    root = "/phantom/visual"  # the base_link's node: each link's node is under it
    for link, node in nodes.items():
        assert node.startswith(root + "/"), node
        T_base = np.eye(4)
        for part in node[len(root) + 1 :].split("/"):
            local = np.eye(4)
            local[:3, :3] = _from_wxyz(sent[part]["wxyz"])
            local[:3, 3] = sent[part]["position"]
            T_base = T_base @ local
        np.testing.assert_allclose(
            T_base, urdf.get_transform(link, "base_link"), atol=1e-12, err_msg=link
        )


@pytest.mark.timeout(120)
def test_moving_one_joint_sends_only_the_orientations_of_the_frames_it_turns(urdf, dev, recorded):
    """After the first pose (every frame, position and orientation, once), the same joint
    values send nothing, and moving one joint sends exactly the frames whose joint transform
    yourdfpy says changed (that joint's own and its mimics': the links downstream follow
    through the scene graph), each its orientation once and no position; the fixed tip frame
    is never sent again. The frames sent are still where yourdfpy puts them."""
    poser, log, nodes = recorded
    values = _joint_values(dev, Q_ALL_TURNED)
    poser.pose([values[n] for n in URDF_JOINTS])
    assert sorted((link, key) for link, key, _ in log) == sorted(
        (link, key) for link in nodes for key in ("wxyz", "position")
    )
    shown = _latest(log)  # what each frame holds: every value sent to it, the last one kept
    before = _relative_transforms(urdf, values)
    log.clear()
    poser.pose([values[n] for n in URDF_JOINTS])
    assert log == []
    moved_by = {}
    for name in URDF_JOINTS:
        values = {**values, name: values[name] + 0.2}
        after = _relative_transforms(urdf, values)
        turned = {link for link in after if not np.allclose(after[link], before[link], atol=1e-12)}
        log.clear()
        poser.pose([values[n] for n in URDF_JOINTS])
        assert sorted(link for link, _, _ in log) == sorted(turned), name
        assert {key for _, key, _ in log} == {"wxyz"}, name
        for link, pose in _latest(log).items():
            shown[link].update(pose)
        for link, T in after.items():  # nothing left where it was: every frame is right
            np.testing.assert_allclose(
                _from_wxyz(shown[link]["wxyz"]), T[:3, :3], atol=1e-12, err_msg=link
            )
            np.testing.assert_allclose(shown[link]["position"], T[:3, 3], atol=1e-15)
        moved_by[name], before = turned, after
    # the expectation above, spelt out for this URDF
    assert moved_by == {
        "yaw": {"turret"},
        "shoulder": {"proximal_link"},
        "elbow": {"distal_link", "crank_link", "coupler_link"},
    }
