"""The mocap-driven person of the simulator (irdepth.sim.humanoid)."""
import numpy as np
import pybullet
import pytest

from irdepth.errors import InputError
from irdepth.sim import humanoid as hm
from irdepth.sim.humanoid import MOTIONS, Humanoid, Placement

# Tolerances, in one place
HEIGHT_REL_TOL = 0.05        # standing height vs height_m
FLOOR_TOL_M = 0.02           # lowest vertex vs floor_y_m
SPEED_RANGE_MPS = (0.8, 2.0)  # walking speed along the chosen direction
DEPTH_TOL_M = 0.3            # root depth vs depth_m
STEP_S = 1.0 / 30.0
TORSO_STEP_M = 0.08          # pelvis/chest/head move per 1/30 s: 3-4.5 cm, but 6.9 cm once,
                             # where the walk clip itself turns the pelvis 7 deg in one frame
LIMB_STEP_M = 0.15           # any vertex per 1/30 s: a swing foot peaks near 4 m/s in gait
JUMP_EPS_S = 1e-4            # half-width of the window checked across a cycle boundary
JUMP_TOL_M = 0.003           # max move within 2 * JUMP_EPS_S (a 15 m/s vertex; a pose jump
                             # would be centimetres whatever the window)
FK_TOL = 1e-6                # our forward kinematics vs pybullet's, metres / matrix entries

PLACE = Placement(floor_y_m=1.1, start_x_m=-1.0, depth_m=2.5, height_m=1.75)


@pytest.fixture(scope="module")
def walker():
    return Humanoid("walk", PLACE)


def test_standing_height_matches_height_m(walker):
    """The walking figure's tallest vertical extent over a cycle is the standing height."""
    ts = np.linspace(0.0, walker.duration_s, 40, endpoint=False)
    extent = max(np.ptp(walker.mesh_at(t)[0][:, 1]) for t in ts)
    assert extent == pytest.approx(PLACE.height_m, rel=HEIGHT_REL_TOL)


@pytest.mark.parametrize("height_m", [1.55, 1.9])
def test_height_scales(height_m):
    person = Humanoid("walk", Placement(1.1, 0.0, 2.5, height_m=height_m))
    ts = np.linspace(0.0, person.duration_s, 40, endpoint=False)
    extent = max(np.ptp(person.mesh_at(t)[0][:, 1]) for t in ts)
    assert extent == pytest.approx(height_m, rel=HEIGHT_REL_TOL)


def test_feet_on_floor(walker):
    """Lowest point (largest y, y is down) on the floor at many times over two cycles."""
    ts = np.linspace(0.0, 2 * walker.duration_s, 23)
    lowest = np.array([walker.mesh_at(t)[0][:, 1].max() for t in ts])
    assert np.all(np.abs(lowest - PLACE.floor_y_m) < FLOOR_TOL_M)
    assert np.all(lowest <= PLACE.floor_y_m + FLOOR_TOL_M)


def test_walking_speed_and_depth(walker):
    T = walker.duration_s
    speed = (walker.root_at(2 * T)[0] - walker.root_at(0.0)[0]) / (2 * T)
    assert SPEED_RANGE_MPS[0] < speed < SPEED_RANGE_MPS[1]
    roots = np.array([walker.root_at(t) for t in np.linspace(0.0, 3 * T, 61)])
    assert np.all(np.abs(roots[:, 2] - PLACE.depth_m) < DEPTH_TOL_M)
    assert walker.root_at(0.0)[0] == pytest.approx(PLACE.start_x_m, abs=1e-9)
    # Each cycle adds the same forward displacement, and only forward
    step = walker.root_at(0.37 + T) - walker.root_at(0.37)
    assert step[0] == pytest.approx(speed * T, rel=1e-9)
    assert np.abs(step[1:]).max() < 1e-9


def test_motion_is_continuous(walker):
    """No jumps, within a cycle or across the cycle boundary."""
    T = walker.duration_s
    names = walker.part_names()
    _, faces, part = walker.mesh_at(0.0)
    vertex_part = np.zeros(walker.mesh_at(0.0)[0].shape[0], dtype=int)
    vertex_part[faces.ravel()] = np.repeat(part, 3)
    torso = np.isin(vertex_part, [names.index(n) for n in ("pelvis", "chest", "head")])
    worst_any, worst_torso = 0.0, 0.0
    for t in np.arange(0.0, 2 * T, 0.01):
        move = np.linalg.norm(walker.mesh_at(t + STEP_S)[0] - walker.mesh_at(t)[0], axis=1)
        worst_any = max(worst_any, move.max())
        worst_torso = max(worst_torso, move[torso].max())
    assert worst_any < LIMB_STEP_M
    assert worst_torso < TORSO_STEP_M
    # Across the boundary the mesh moves by speed x window, not by a pose jump
    for k in (1, 2):
        jump = np.abs(walker.mesh_at(k * T + JUMP_EPS_S)[0]
                      - walker.mesh_at(k * T - JUMP_EPS_S)[0]).max()
        assert jump < JUMP_TOL_M


@pytest.mark.parametrize("motion", ["punch", "dance_a"])
def test_other_clips_loop_in_place(motion):
    """Non-travelling clips repeat without drift and without a jump at the cycle boundary;
    'punch' does not loop in the mocap and is played forward then backward."""
    person = Humanoid(motion, PLACE)
    T = person.duration_s
    for t in (0.0, 0.3 * T, 0.8 * T):
        np.testing.assert_allclose(person.root_at(t + 5 * T), person.root_at(t), atol=1e-9)
    assert person.root_at(0.0)[0] == pytest.approx(PLACE.start_x_m, abs=1e-9)
    for t in (T, 3 * T, 0.5 * T):  # 0.5 T: where 'punch' turns round
        jump = np.abs(person.mesh_at(t + JUMP_EPS_S)[0] - person.mesh_at(t - JUMP_EPS_S)[0]).max()
        assert jump < JUMP_TOL_M


def test_topology_is_constant(walker):
    v0, f0, p0 = walker.mesh_at(0.0)
    v1, f1, p1 = walker.mesh_at(0.77)
    assert v0.shape == v1.shape and v0.dtype == np.float64
    assert f0.dtype == np.int32 and p0.dtype == np.int16
    np.testing.assert_array_equal(f0, f1)
    np.testing.assert_array_equal(p0, p1)
    assert 2000 <= len(f0) <= 6000
    assert f0.min() == 0 and f0.max() == len(v0) - 1
    assert walker.n_parts == 15 == len(walker.part_names()) == p0.max() + 1
    assert not np.allclose(v0, v1)


def test_direction_minus_one_turns_the_figure_around():
    """direction=-1 is the direction=+1 figure turned by 180 degrees about the vertical
    through (start_x_m, depth_m): x and z flip about that axis, y is unchanged."""
    right = Humanoid("walk", PLACE)
    left = Humanoid("walk", Placement(PLACE.floor_y_m, PLACE.start_x_m, PLACE.depth_m,
                                      direction=-1.0))
    centre = np.array([PLACE.start_x_m, 0.0, PLACE.depth_m])
    turn = np.array([-1.0, 1.0, -1.0])
    for t in (0.0, 0.4, 1.9):
        np.testing.assert_allclose(left.mesh_at(t)[0] - centre,
                                   (right.mesh_at(t)[0] - centre) * turn, atol=1e-9)
    T = left.duration_s
    assert left.root_at(T)[0] - left.root_at(0.0)[0] < -SPEED_RANGE_MPS[0] * T


def test_walker_faces_across_the_view(walker):
    """Walking to +x the person's right side is toward the camera: the right hip is nearer."""
    names = walker.part_names()
    v, faces, part = walker.mesh_at(0.5)
    z_mean = {n: v[faces[part == names.index(n)].ravel(), 2].mean()
              for n in ("right_thigh", "left_thigh")}
    assert z_mean["left_thigh"] - z_mean["right_thigh"] > 0.1


def test_mocap_columns_follow_deepmimic_order():
    """Column of each joint in a mocap row, as pybullet_envs' humanoid_pose_interpolator
    reads it."""
    skel = hm._read_skeleton(hm._URDF_PATH, 0.25)
    columns = {skel.names[link]: col for link, col in skel.mocap_columns}
    assert columns == {
        "chest": 8, "neck": 12, "right_hip": 16, "right_knee": 20, "right_ankle": 21,
        "right_shoulder": 25, "right_elbow": 29, "left_hip": 30, "left_knee": 34,
        "left_ankle": 35, "left_shoulder": 39, "left_elbow": 43}


def test_forward_kinematics_matches_pybullet():
    """Link frames from our URDF chain equal pybullet's for raw mocap frames."""
    skel = hm._read_skeleton(hm._URDF_PATH, 0.25)
    _, _, root_pos, root_q, sph_q, rev_a = hm._read_clip("walk", skel)
    xyzw = lambda q: [q[1], q[2], q[3], q[0]]  # noqa: E731
    cid = pybullet.connect(pybullet.DIRECT)
    try:
        body = pybullet.loadURDF(hm._URDF_PATH, globalScaling=0.25, physicsClientId=cid)
        index = {pybullet.getJointInfo(body, j, physicsClientId=cid)[12].decode(): j
                 for j in range(pybullet.getNumJoints(body, physicsClientId=cid))}
        for frame in (0, 11, 25):
            pybullet.resetBasePositionAndOrientation(body, root_pos[frame].tolist(),
                                                     xyzw(root_q[frame]), physicsClientId=cid)
            joint_rot = np.tile(np.eye(3), (len(skel.names), 1, 1))
            for k, link in enumerate(skel.spherical):
                pybullet.resetJointStateMultiDof(body, index[skel.names[link]],
                                                 xyzw(sph_q[frame, k]), physicsClientId=cid)
                joint_rot[link] = hm._quat_to_matrix(sph_q[frame, k])
            for k, link in enumerate(skel.revolute):
                pybullet.resetJointState(body, index[skel.names[link]], rev_a[frame, k],
                                         physicsClientId=cid)
                joint_rot[link] = hm._axis_angle_matrix(skel.axis[[link]], rev_a[frame, [k]])[0]
            rot, pos = hm._forward_kinematics(skel, root_pos[frame],
                                              hm._quat_to_matrix(root_q[frame]), joint_rot)
            for i, name in enumerate(skel.names[1:], start=1):
                state = pybullet.getLinkState(body, index[name], computeForwardKinematics=True,
                                              physicsClientId=cid)
                np.testing.assert_allclose(pos[i], state[4], atol=FK_TOL)
                np.testing.assert_allclose(
                    rot[i], np.reshape(pybullet.getMatrixFromQuaternion(state[5]), (3, 3)),
                    atol=FK_TOL)
    finally:
        pybullet.disconnect(cid)


def test_unknown_motion_names_the_known_ones():
    with pytest.raises(ValueError, match=r"unknown motion 'moonwalk'.*walk, run"):
        Humanoid("moonwalk", PLACE)


@pytest.mark.parametrize("placement, match", [
    (Placement(1.1, 0.0, 2.5, direction=0.5), "direction must be"),
    (Placement(1.1, 0.0, 2.5, height_m=0.0), "height_m must be"),
    (Placement(float("nan"), 0.0, 2.5), "must be finite"),
])
def test_bad_placement_is_refused(placement, match):
    with pytest.raises(InputError, match=match):
        Humanoid("walk", placement)


def test_time_must_be_finite(walker):
    with pytest.raises(InputError, match="time must be finite"):
        walker.mesh_at(float("nan"))


@pytest.mark.parametrize("motion", MOTIONS)
def test_every_motion_is_placed(motion):
    """For every clip: root at start_x_m at t = 0, the lowest point over a cycle on the floor
    (never below it by more than the tolerance) and the root's mean depth at depth_m."""
    person = Humanoid(motion, PLACE, subdivisions=1)
    ts = np.linspace(0.0, person.duration_s, 97, endpoint=False)
    lowest = max(person.mesh_at(t)[0][:, 1].max() for t in ts)
    assert lowest == pytest.approx(PLACE.floor_y_m, abs=FLOOR_TOL_M)
    assert lowest <= PLACE.floor_y_m + 0.005
    assert person.root_at(0.0)[0] == pytest.approx(PLACE.start_x_m, abs=1e-9)
    depth = np.mean([person.root_at(t)[2] for t in ts])
    assert depth == pytest.approx(PLACE.depth_m, abs=0.05)
