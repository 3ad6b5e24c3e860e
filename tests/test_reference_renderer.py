import numpy as np

from nerfgym.cameras import Camera, camera_rays, look_at, pose_from_xyyaw, project
from nerfgym.capture import CaptureConfig, aerial_poses
from nerfgym.render.reference import ReferenceRenderer
from nerfgym.town import Label

GROUND = [Label.ROAD, Label.MARKING, Label.SIDEWALK, Label.GRASS]


def test_depth_matches_the_ground_plane(renderer):
    cam = Camera.from_fov(64, 48, 70.0)
    poses = np.stack([look_at(np.array([1.6, -1.0, 2.5]), np.array([1.6, 1.5, 0.0])),
                      pose_from_xyyaw(0.8, -0.22, 0.0, 0.2, -0.3)])
    rgb, depth, labels = renderer.render_with_labels(poses, cam)
    o, d = camera_rays(poses, cam)
    analytic = -o[..., 2] / d[..., 2]
    on_ground = np.isin(labels, GROUND)
    assert on_ground.mean() > 0.4
    assert np.abs(depth[on_ground] - analytic[on_ground]).max() < 1e-3


def test_depth_matches_a_house_face(town, renderer):
    h = max(town.houses, key=lambda h: (h.x1 - h.x0) * h.height)
    eye = np.array([(h.x0 + h.x1) / 2, h.y0 - 0.03, h.height / 2])  # inside the 4 cm gap south of the house
    c2w = look_at(eye, eye + np.array([0.6, 1.0, 0.2]))
    cam = Camera.from_fov(48, 48, 90.0)
    _, depth, labels = renderer.render_with_labels(c2w[None], cam)
    o, d = camera_rays(c2w[None], cam)
    t = (h.y0 - o[..., 1]) / d[..., 1]
    p = o + t[..., None] * d
    x, z = p[..., 0], p[..., 2]
    on_face = (t > 0) & (x > h.x0 + 1e-3) & (x < h.x1 - 1e-3) & (z > 1e-3) & (z < h.height - 1e-3)
    assert on_face.sum() > 100
    assert np.isin(labels[on_face], [Label.WALL, Label.WINDOW, Label.DOOR]).all()
    assert np.abs(depth[on_face] - t[on_face]).max() < 1e-3
    assert len(np.unique(depth[on_face].round(3))) > 20  # an oblique view: depths really vary


def test_sky_above_and_road_below_a_car_camera(town, renderer):
    lane = town.road.get_lane(("1,0>1,1:o", "1,0>1,1:i", 0))
    x, y = lane.position(0.3, 0)
    rgb, depth, labels = renderer.render_with_labels(pose_from_xyyaw(x, y, lane.heading_at(0), 0.2)[None],
                                                     Camera.from_fov(32, 32, 90.0))
    assert labels[0, 0, 16] == Label.SKY and np.isinf(depth[0, 0, 16])
    assert labels[0, -1, 16] in (Label.ROAD, Label.MARKING)
    assert rgb[0, 0, 16, 2] > rgb[0, 0, 16, 0]  # the sky is blue
    assert rgb.dtype == np.uint8 and depth.dtype == np.float32


def test_shadows_darken_the_ground(renderer):
    """Road pixels in a house's shadow are darker than sunlit road pixels."""
    cam = Camera.from_fov(96, 96, 70.0)
    rgb, _, labels = renderer.render_with_labels(look_at(np.array([3.2, 3.2, 6.0]), np.array([3.2, 3.21, 0.0]))[None],
                                                 cam)
    grass = rgb[0][labels[0] == Label.GRASS].mean(axis=1)
    assert np.percentile(grass, 5) < 0.7 * np.percentile(grass, 60)


def test_every_aerial_view_sees_the_town(town, renderer):
    cfg = CaptureConfig()
    poses = aerial_poses(town, cfg)
    assert len(poses) == 100
    cam = Camera.from_fov(64, 48, cfg.aerial_hfov)  # coverage is a fraction: a coarse grid measures it
    _, depth, _ = renderer.render_with_labels(poses, cam)
    o, d = camera_rays(poses, cam)
    p = o + depth[..., None] * d
    x0, y0, x1, y1 = town.bounds
    inside = np.isfinite(depth) & (p[..., 0] >= x0) & (p[..., 0] <= x1) & (p[..., 1] >= y0) & (p[..., 1] <= y1)
    share = inside.mean(axis=(1, 2))
    assert share.min() >= 0.5 and share.mean() >= 0.9  # the outer rows fly over the outer houses


def test_the_lawnmower_sees_every_house_from_several_views(town):
    """The outer ring of houses lies under the pass, not at its images' edges (as with the earlier inset)."""
    roofs = np.array([[(h.x0 + h.x1) / 2, (h.y0 + h.y1) / 2, h.height] for h in town.houses])
    seen = {}
    for inset in (CaptureConfig().lawnmower_inset, 2.57):
        cfg = CaptureConfig(lawnmower_inset=inset)
        cam = Camera.from_fov(cfg.aerial_width, cfg.aerial_height, cfg.aerial_hfov)
        seen[inset] = np.zeros(len(roofs), int)
        for c2w in aerial_poses(town, cfg):
            uv, depth = project(roofs, c2w, cam)
            seen[inset] += (depth > 0) & (uv[:, 0] >= 0) & (uv[:, 0] < cam.width) & (uv[:, 1] >= 0) & \
                (uv[:, 1] < cam.height)
    assert seen[CaptureConfig().lawnmower_inset].min() >= 3 and seen[2.57].min() < 3


def test_street_passes_look_at_the_walls(town, renderer):
    """The low passes along the streets see walls about head-on, where the high pass sees them edge-on."""
    cam = Camera.from_fov(64, 48, CaptureConfig().aerial_hfov)
    share = {}
    for name, cfg in (("high", CaptureConfig()), ("street", CaptureConfig(lawnmower=0, orbit=0, street_views=24))):
        poses = aerial_poses(town, cfg)
        _, _, labels = renderer.render_with_labels(poses, cam)
        share[name] = np.isin(labels, [Label.WALL, Label.WINDOW, Label.DOOR]).mean(axis=(1, 2))
    assert len(share["street"]) == 24 and share["street"].min() > 0.1
    assert share["street"].mean() > 2 * share["high"].mean()


def test_rendering_is_deterministic(town, renderer):
    poses = aerial_poses(town, CaptureConfig())[:3]
    cam = Camera.from_fov(40, 30, 70.0)
    a = renderer.render_with_labels(poses, cam)
    b = ReferenceRenderer(town).render_with_labels(poses, cam)
    for x, y in zip(a, b, strict=True):
        assert x.tobytes() == y.tobytes()


def test_batch_equals_single(town, renderer):
    poses = aerial_poses(town, CaptureConfig())[:4]
    cam = Camera.from_fov(20, 16, 70.0)
    batch, _ = renderer.render(poses, cam)
    assert all(np.array_equal(batch[i], renderer.render(poses[i:i + 1], cam)[0][0]) for i in range(4))


def test_the_town_has_details(renderer):
    cam = Camera.from_fov(160, 120, 70.0)
    _, _, labels = renderer.render_with_labels(aerial_poses(renderer.town, CaptureConfig())[::7], cam)
    for label in set(Label) - {Label.SKY}:  # the oblique drone camera never sees the sky
        assert (labels == label).any(), f"no {label.name} pixel in 15 aerial views"
