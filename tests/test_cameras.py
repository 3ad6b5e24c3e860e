import warnings

import numpy as np
import pytest

from nerfgym.cameras import Camera, camera_rays, look_at, pose_from_xyyaw, project, rotation_from_axis_angle, yaw_of
from nerfgym.errors import ConfigError


def test_look_at_follows_the_opengl_convention():
    c2w = look_at(np.array([1.0, 2.0, 3.0]), np.array([1.0, 2.0, 0.0]) + [0.0, 1e-3, 0.0])
    assert np.allclose(-c2w[:3, 2], [0, 0, -1], atol=1e-3)  # the camera looks down its -z axis
    assert np.allclose(c2w[:3, :3].T @ c2w[:3, :3], np.eye(3))
    assert np.linalg.det(c2w[:3, :3]) == pytest.approx(1.0)


def test_car_pose_yaw_and_up():
    c2w = pose_from_xyyaw(0.5, -1.0, 2.0, 0.2)
    assert yaw_of(c2w) == pytest.approx(2.0)
    assert c2w[2, 1] == pytest.approx(1.0)  # image up is world up for a level camera
    assert np.allclose(c2w[:3, 3], [0.5, -1.0, 0.2])


def test_rays_and_projection_are_inverse():
    cam = Camera.from_fov(40, 30, 80.0)
    c2w = pose_from_xyyaw(1.0, 1.0, 0.7, 0.2, -0.1)
    o, d = camera_rays(c2w[None], cam)
    v, u = 7, 31
    point = o[0, v, u] + 2.5 * d[0, v, u]
    px, depth = project(point[None], c2w, cam)
    assert np.allclose(px[0], [u + 0.5, v + 0.5])
    assert depth[0] == pytest.approx(2.5)  # unit viewing-axis directions: t is depth
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # points in the camera's plane project quietly, at depth 0
        _, depth = project(np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 0.0]]), np.eye(4), cam)
    assert np.all(depth == 0.0)


def test_image_v_grows_downwards():
    cam = Camera.from_fov(10, 10, 90.0)
    _, d = camera_rays(pose_from_xyyaw(0, 0, 0, 1.0)[None], cam)
    assert d[0, 0, 5, 2] > 0 > d[0, -1, 5, 2]  # the top row looks up, the bottom row down


def test_rotation_vector():
    r = rotation_from_axis_angle(np.array([0, 0, np.pi / 2]))
    assert np.allclose(r @ [1, 0, 0], [0, 1, 0])


@pytest.mark.parametrize("args", [(0, 10, 60.0), (10, 10, 0.0), (10, 10, 180.0)])
def test_bad_camera(args):
    with pytest.raises(ConfigError):
        Camera.from_fov(*args)


def test_offset_cameras_move_up_pitch_up_and_roll_about_their_own_axes():
    from nerfgym.cameras import offset_c2w, poses_from_xyyaw

    c2w = poses_from_xyyaw(np.array([1.0, 2.0]), np.array([0.5, -1.0]), np.array([0.3, 2.0]), 0.2, -0.1)
    assert np.array_equal(offset_c2w(c2w, np.zeros((2, 3))), c2w)
    up = offset_c2w(c2w, [[0.05, 0.0, 0.0]] * 2)
    assert np.allclose(up[:, :3, 3] - c2w[:, :3, 3], [0.0, 0.0, 0.05]) and np.allclose(up[:, :3, :3], c2w[:, :3, :3])
    pitched = offset_c2w(c2w, [[0.0, 0.1, 0.0]] * 2)  # looks 0.1 rad higher: from -0.1 to level
    assert np.allclose(-pitched[:, 2, 2], 0.0, atol=1e-12)
    rolled = offset_c2w(c2w, [[0.0, 0.0, 0.2]] * 2)
    assert np.allclose(rolled[:, :3, 2], c2w[:, :3, 2])  # the viewing axis stays
    assert np.allclose(np.arcsin(rolled[:, 2, 0] / np.cos(0.1)), 0.2)  # the right axis tilts by the roll
    for m in (pitched, rolled):
        assert np.allclose(m[:, :3, :3] @ m[:, :3, :3].transpose(0, 2, 1), np.eye(3))
