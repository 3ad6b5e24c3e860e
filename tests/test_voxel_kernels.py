"""The fused numba kernels against torch autograd on the same samples; the grid's ray helpers."""

import numpy as np
import torch

from nerfgym.field import grid_kernels as gk
from nerfgym.field import sparse_kernels as sk
from nerfgym.field import voxel_kernels as vk
from nerfgym.grid import DENSITY_SCALE, DENSITY_SHIFT, box_and_background, box_interval, density, raw_density

LO, HI = np.array([0.0, 0.0, 0.0]), np.array([1.0, 0.8, 0.6])
STEP = 0.03
SKY = (np.array([0.3, 0.5, 0.9]), np.array([0.8, 0.85, 0.9]), np.array([0.3, 0.4, 0.2]))


def _rays(rng, n):
    targets = rng.uniform(LO + 0.1, HI - 0.1, (n, 3))
    origins = targets + rng.normal(0, 1, (n, 3)) * [0.3, 0.3, 0.1] + [0, 0, 1.0]
    dirs = targets - origins
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    return origins, dirs


def _torch_render(grid, o, d, jitter, sparsity=0.0, free=0.0, margin=0.0, target_depth=None, w_depth=None):
    """The kernel's forward pass written with torch ops, one ray at a time (its line-of-sight prior ``free`` on
    the rays with a ``w_depth``)."""
    res = torch.tensor(grid.shape[:3])
    scale = (res - 1) / torch.tensor(HI - LO)
    out_rgb, out_depth, priors = [], [], []
    for r in range(len(o)):
        t0, t1 = box_interval(*o[r].detach().numpy(), *d[r].detach().numpy(), LO, HI)
        n = int((t1 - t0) / STEP) + 1 if t1 > t0 else 0
        ts = [t0 + (k + jitter[r]) * STEP for k in range(n) if t0 + (k + jitter[r]) * STEP <= t1]
        T = torch.tensor(1.0, dtype=torch.float64)
        C = torch.zeros(3, dtype=torch.float64)
        D = torch.tensor(0.0, dtype=torch.float64)
        prior = torch.tensor(0.0, dtype=torch.float64)
        for t in ts:
            p = o[r] + t * d[r]
            u = (p - torch.tensor(LO)) * scale
            i0 = torch.clamp(torch.floor(u.detach()).long(), torch.zeros(3, dtype=torch.long), res - 2)
            f = torch.clamp(u - i0, 0, 1)
            raw = 0
            for c in range(8):
                bits = torch.tensor([c & 1, (c >> 1) & 1, (c >> 2) & 1])
                w = torch.prod(torch.where(bits == 1, f, 1 - f))
                idx = i0 + bits
                raw = raw + w * grid[idx[0], idx[1], idx[2]]
            sigma = torch.nn.functional.softplus(raw[0] + DENSITY_SHIFT) * DENSITY_SCALE
            alpha = 1 - torch.exp(-sigma * STEP)
            prior = prior + sparsity * torch.log1p(2 * sigma**2)
            if free and w_depth[r] > 0 and t < target_depth[r] - margin:
                prior = prior + free * w_depth[r] * sigma * STEP
            C = C + T * alpha * torch.sigmoid(raw[1:])
            D = D + T * alpha * t
            T = T * (1 - alpha)
        dn = d[r].detach().numpy()
        bg = SKY[1] + (SKY[0] - SKY[1]) * np.sqrt(dn[2]) if dn[2] > 0 else SKY[2]
        out_rgb.append(C + T * torch.tensor(bg))
        out_depth.append(D)
        priors.append(prior)
    return torch.stack(out_rgb), torch.stack(out_depth), torch.stack(priors)


def test_numba_gradients_match_torch_autograd():
    rng = np.random.default_rng(0)
    grid = rng.normal(0, 1.0, (6, 5, 4, 4)).astype(np.float32)
    origins, dirs = _rays(rng, 12)
    jitter = rng.uniform(0, 1, 12)
    target = rng.uniform(0, 1, (12, 3))
    target_depth = rng.uniform(0.5, 1.5, 12)
    w_rgb, w_depth = rng.uniform(0.5, 1.5, 12), np.where(np.arange(12) % 3 == 0, 0.7, 0.0)
    occ = np.ones((5, 4, 3), dtype=np.bool_)
    grads = np.zeros(grid.shape, dtype=np.float32)
    mark = np.zeros(grid.shape[:3], dtype=np.uint8)
    out = [np.zeros((12, 3)), np.zeros(12), np.zeros(12), np.zeros((12, 3)), np.zeros((12, 3))]
    priors = np.array([0.01, 0.5, 0.05])  # sparsity, line of sight, its margin [m]
    vk.train_rays(origins, dirs, jitter, target, target_depth, w_rgb, w_depth, priors, grid, occ, 1, LO, HI, STEP,
                  *SKY, 2, grads, mark, np.zeros(sk.brick_shape(grid.shape), np.uint8), True, *out,
                  np.zeros((2, 0, 0, 0), np.uint16))
    rgb, depth, loss, g_o, g_d = out

    tg = torch.tensor(grid, dtype=torch.float64, requires_grad=True)
    to = torch.tensor(origins, requires_grad=True)
    td = torch.tensor(dirs, requires_grad=True)
    t_rgb, t_depth, t_prior = _torch_render(tg, to, td, jitter, sparsity=0.01, free=0.5, margin=0.05,
                                            target_depth=target_depth, w_depth=w_depth)
    t_loss = (torch.tensor(w_rgb) * ((t_rgb - torch.tensor(target)) ** 2).mean(1)
              + torch.tensor(w_depth) * (t_depth - torch.tensor(target_depth)) ** 2 + t_prior)
    t_loss.sum().backward()

    assert np.allclose(rgb, t_rgb.detach().numpy(), atol=1e-5)
    assert np.allclose(depth, t_depth.detach().numpy(), atol=1e-5)
    assert np.allclose(loss, t_loss.detach().numpy(), atol=1e-6)
    g = grads
    assert np.abs(g).max() > 1e-3  # the comparison is not vacuous
    assert np.allclose(g, tg.grad.numpy(), atol=2e-5, rtol=1e-3)
    assert np.allclose(g_o, to.grad.numpy(), atol=1e-4, rtol=1e-3)
    assert np.allclose(g_d, td.grad.numpy(), atol=1e-4, rtol=1e-3)
    assert (mark > 0).sum() == (np.abs(tg.grad.numpy()).sum(-1) > 0).sum()


def test_the_chunks_of_a_phase_touch_disjoint_vertices():
    """ray_chunks: every ray once; within a phase no two chunks touch one vertex (so they share one gradient
    buffer); those that cross every slab in the last phase."""
    rng = np.random.default_rng(7)
    grid = rng.normal(0, 1.0, (21, 17, 12, 4)).astype(np.float32)
    origins, dirs = _rays(rng, 200)
    origins[:10], dirs[:10] = [-0.5, 0.4, 0.3], [1.0, 0.0, 0.0]  # and ten that cross the whole box
    res = np.array(grid.shape[:3])
    order, starts = vk.ray_chunks(origins, dirs, LO, HI, res, 3)
    assert sorted(order) == list(range(200)) and starts[2, -1] == 200
    assert starts[1, 0] > 50 and starts[2, -1] - starts[2, 0] >= 10  # (these rays are steep for so small a box)
    assert set(range(10)) <= set(order[starts[2, 0]:])  # the ten that cross every slab
    for p in range(2):
        touched = []
        for c in range(3):
            rays = order[starts[p, c]:starts[p, c + 1]]
            mark = np.zeros(grid.shape[:3], np.uint8)
            n = len(rays)
            out = [np.zeros((n, 3)), np.zeros(n), np.zeros(n), np.zeros((0, 3)), np.zeros((0, 3))]
            vk.train_rays(origins[rays], dirs[rays], np.full(n, 0.5), np.zeros((n, 3)), np.zeros(n), np.ones(n),
                          np.zeros(n), np.zeros(3), grid, np.ones((20, 16, 11), np.bool_), 1, LO, HI, STEP, *SKY, 1,
                          np.zeros_like(grid), mark, np.zeros(sk.brick_shape(grid.shape), np.uint8), False, *out,
                          np.zeros((1, 0, 0, 0), np.uint16))
            touched.append(mark > 0)
        assert sum(t.sum() for t in touched) > 0
        assert (sum(t.astype(int) for t in touched) <= 1).all()


def test_render_matches_training_forward():
    rng = np.random.default_rng(1)
    grid = rng.normal(0, 1.0, (6, 5, 4, 4)).astype(np.float32)
    origins, dirs = _rays(rng, 20)
    jitter = np.full(20, 0.5)
    occ = np.ones((5, 4, 3), dtype=np.bool_)
    rgb, depth, acc = np.zeros((20, 3)), np.zeros(20), np.zeros(20)
    vk.render_rays(origins, dirs, jitter, grid, occ, 1, LO, HI, STEP, *SKY, rgb, depth, acc)
    t_rgb, t_depth, _ = _torch_render(torch.tensor(grid, dtype=torch.float64), torch.tensor(origins),
                                      torch.tensor(dirs), jitter)
    assert np.allclose(rgb, t_rgb.numpy(), atol=1e-5) and np.allclose(depth, t_depth.numpy(), atol=1e-5)
    assert ((acc >= 0) & (acc <= 1)).all()


def test_sparse_adam_touches_only_marked_vertices():
    rng = np.random.default_rng(2)
    grid = rng.normal(0, 1, (5, 4, 3, 4)).astype(np.float32)
    before = grid.copy()
    mark, bricks = np.zeros(grid.shape[:3], np.uint8), np.zeros(sk.brick_shape(grid.shape), np.uint8)
    for v in ((1, 2, 0), (4, 3, 2)):
        mark[v] = bricks[tuple(np.array(v) >> sk.BRICK_SHIFT)] = 1
    touched, touched_bricks = sk.take_marked(mark, bricks)
    assert touched.tolist() == [(1 * 4 + 2) * 3 + 0, (4 * 4 + 3) * 3 + 2] and not mark.any() and not bricks.any()
    assert touched_bricks.tolist() == [0, 1]  # bricks (0, 0, 0) and (1, 0, 0) of a 2 x 1 x 1
    grads = np.zeros(grid.shape, np.float32)
    grads[1, 2, 0] = 3.0
    grads[4, 3, 2] = -1.0
    m, v = np.zeros_like(grid), np.zeros_like(grid)
    ema, ema_k = grid.copy(), np.zeros(grid.shape[:3], np.int32)
    sk.adam_step(grid, m, v, grads, touched, np.full(4, 0.1), 0.9, 0.99, 1e-8, 1, np.zeros(4), ema, ema_k, 0, 0.9)
    assert np.allclose(grid[1, 2, 0] - before[1, 2, 0], -0.1, atol=1e-6)  # Adam's first step: lr * sign
    assert np.allclose(grid[4, 3, 2] - before[4, 3, 2], 0.1, atol=1e-6)
    untouched = np.ones(grid.shape[:3], bool)
    untouched[1, 2, 0] = untouched[4, 3, 2] = False
    assert np.array_equal(grid[untouched], before[untouched])
    assert not grads.any()  # the buffer is cleared for the next step


def test_the_gather_finds_every_vertex_the_backward_pass_touched():
    """The kernel's marks, gathered brick by brick, are exactly the vertices whose gradient it wrote."""
    rng = np.random.default_rng(5)
    grid = rng.normal(0, 1.0, (11, 9, 6, 4)).astype(np.float32)
    origins, dirs = _rays(rng, 30)
    grads = np.zeros(grid.shape, np.float32)
    mark, bricks = np.zeros(grid.shape[:3], np.uint8), np.zeros(sk.brick_shape(grid.shape), np.uint8)
    out = [np.zeros((30, 3)), np.zeros(30), np.zeros(30), np.zeros((30, 3)), np.zeros((30, 3))]
    vk.train_rays(origins, dirs, rng.uniform(0, 1, 30), rng.uniform(0, 1, (30, 3)), np.zeros(30), np.ones(30),
                  np.zeros(30), np.zeros(3), grid, np.ones((3, 3, 2), np.bool_), 4, LO, HI, STEP, *SKY, 2, grads, mark,
                  bricks, False, *out, np.zeros((2, 0, 0, 0), np.uint16))
    expected = np.flatnonzero(mark)
    written = np.flatnonzero(np.abs(grads).sum(3))
    touched, touched_bricks = sk.take_marked(mark, bricks)
    assert len(touched) == len(expected) > 50 and np.array_equal(touched, expected)  # in memory order
    assert set(written) <= set(touched)  # a touched vertex may get a zero gradient; none is missed
    by, bz = sk.brick_shape(grid.shape)[1:]
    i, j, k = np.unravel_index(touched, grid.shape[:3])
    assert np.array_equal(touched_bricks, np.unique(((i >> 2) * by + (j >> 2)) * bz + (k >> 2)))


def test_the_lazy_moving_average_is_the_dense_one():
    """Adam's steps on random vertices, each bringing a vertex's average up to date before it changes the vertex, then
    a read of everything, give the average that updating every vertex at every update gives."""
    rng = np.random.default_rng(3)
    shape = (10, 7, 9)
    grid = rng.normal(0, 1, (*shape, 4)).astype(np.float32)
    lazy, dense = grid.copy(), grid.copy()
    m, v, grads = np.zeros_like(grid), np.zeros_like(grid), np.zeros_like(grid)
    ema_k = np.zeros(shape, np.int32)
    keep, count = 0.85, 0
    for step in range(1, 60):
        touched = np.flatnonzero(rng.uniform(size=grid[..., 0].size) < 0.3)
        grads.reshape(-1, 4)[touched] = rng.normal(0, 1, (len(touched), 4))
        sk.adam_step(grid, m, v, grads, touched, np.full(4, 0.05), 0.9, 0.99, 1e-8, step, np.zeros(4), lazy, ema_k,
                     count, keep)
        if step % 4 == 0:
            count += 1
            dense += (1 - keep) * (grid - dense)
    assert np.abs(lazy - dense).max() > 0.05  # lagging behind until read
    sk.ema_catch_up(grid, lazy, ema_k, count, keep)
    assert (ema_k == count).all() and np.abs(lazy - dense).max() < 1e-5
    assert np.abs(dense - grid).max() > 0.05  # the average lags the grid: the test can tell them apart


def test_a_checkpoint_counting_the_average_per_brick_loads_per_vertex():
    """Checkpoints before 2026-12-25 count the lazy average's updates per 4x4x4 brick: each vertex takes its brick's."""
    from nerfgym.field.config import FieldConfig
    from nerfgym.field.voxel import VoxelField

    config = FieldConfig(resolution=40, coarse_stages=0, upsample_steps=())
    field = VoxelField(config, np.array([[0, 0, 0], [1, 1, 0.3]]), np.zeros(3))
    shape = field.grid.shape[:3]
    state = dict(field.state(), ema_k=np.arange(np.prod(sk.brick_shape(shape))).reshape(sk.brick_shape(shape)))
    field.load_state(state)
    i, j, k = np.indices(shape)
    assert field.ema_k.shape == shape and np.array_equal(field.ema_k, state["ema_k"][i >> 2, j >> 2, k >> 2])


def test_occupancy_follows_the_changed_bricks():
    """The occupancy and its dilation, updated where bricks changed, are the dense passes' (scipy's dilation)."""
    from scipy.ndimage import binary_dilation

    rng = np.random.default_rng(4)
    grid = rng.normal(-2.5, 1, (13, 10, 7, 4)).astype(np.float32)
    shape = ((13 - 2) // 4 + 1, (10 - 2) // 4 + 1, (7 - 2) // 4 + 1)
    raw, occ = np.ones(shape, np.bool_), np.ones(shape, np.bool_)
    everything = np.ones(sk.brick_shape(grid.shape), np.bool_)
    sk.occupancy(grid, raw, occ, everything, 4, 0.0)
    dense = np.array([[[grid[4 * a:4 * a + 5, 4 * b:4 * b + 5, 4 * c:4 * c + 5, 0].max() > 0 for c in
                        range(shape[2])] for b in range(shape[1])] for a in range(shape[0])])
    assert np.array_equal(raw, dense) and 0 < raw.sum() < raw.size
    assert np.array_equal(occ, binary_dilation(dense)) and occ.sum() > raw.sum()
    grid[..., 0] = -5.0  # empty everywhere, every cell updated
    sk.occupancy(grid, raw, occ, everything, 4, 0.0)
    assert not raw.any() and not occ.any()
    grid[8, 4, 4, 0] = 5.0  # in brick (2, 1, 1): cells 1 and 2 along x, 0 and 1 along y and z hold it
    grid[0, 9, 6, 0] = 5.0  # in no changed brick: its cell is left as it was
    changed = np.zeros_like(everything)
    changed[2, 1, 1] = True
    sk.occupancy(grid, raw, occ, changed, 4, 0.0)
    assert raw[1:3, 0:2, 0:2].all() and raw.sum() == 8
    assert np.array_equal(occ, binary_dilation(raw))  # the dilation follows, into the neighbours too
    grid[0, 9, 6, 0] = -5.0
    for _ in range(20):  # random changes, each flagged in its brick: the same as recomputing everything
        changed[:] = False
        for i, j, k in zip(*(rng.integers(0, n, 3) for n in grid.shape[:3]), strict=True):
            grid[i, j, k, 0] = rng.normal(0, 3)
            changed[i >> 2, j >> 2, k >> 2] = True
        sk.occupancy(grid, raw, occ, changed, 4, 0.0)
        again, dilated = np.ones_like(raw), np.ones_like(occ)
        sk.occupancy(grid, again, dilated, everything, 4, 0.0)
        assert np.array_equal(raw, again) and np.array_equal(occ, dilated)


def test_clear_air_empties_haze_above_surfaces_only():
    grid = np.zeros((6, 6, 10, 4), np.float32)
    grid[..., 0] = -3.0
    grid[:, :, :2, 0] = 5.0  # the ground, a surface
    grid[:, :, 2:, 0] = 0.0  # haze above it everywhere
    grid[0, 0, 7, 0] = 5.0  # a canopy over column (0, 0): the haze under it stays
    grid[1, 1, 5, 0] = 2.0  # denser than the haze threshold: stays
    cleared = gk.clear_air(grid, solid=4.0, haze=1.0, floor=-3.0)
    assert (grid[:, :, :2, 0] == 5.0).all() and grid[0, 0, 7, 0] == 5.0 and grid[1, 1, 5, 0] == 2.0
    assert (grid[0, 0, 2:7, 0] == 0.0).all()  # under the canopy (the vertex just above a surface stays too)
    assert (grid[0, 0, 9, 0] == -3.0)  # above it, cleared
    assert (grid[2:, 2:, 3:, 0] == -3.0).all() and (grid[2:, 2:, 2, 0] == 0.0).all()
    assert cleared == 35 * 7 - 1 + 1  # 35 plain columns x 7 vertices, less the dense one; 1 over the canopy


def test_box_interval_and_background_of_a_batch():
    origins = np.array([[0.5, 0.4, 0.3], [-1.0, 0.4, 0.3], [0.5, 0.4, 2.0], [-1.0, 0.4, 2.0], [2.0, 0.4, 0.3]])
    dirs = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.6, 0.0, 0.8]])
    near, far, bg = box_and_background(origins, dirs, LO, HI, *SKY)
    assert np.allclose(near[:3], [0.0, 1.0, 1.4]) and np.allclose(far[:3], [0.3, 2.0, 2.0])  # inside, side, top
    assert (far[3:] == near[3:]).all()  # parallel to a slab it is outside of, and pointing away: both miss
    for r in range(len(origins)):
        t0, t1 = box_interval(*origins[r], *dirs[r], LO, HI)
        assert (near[r], far[r]) == (t0, max(t0, t1))
    assert np.allclose(bg[0], SKY[0]) and np.allclose(bg[1:4], SKY[2])  # straight up; level or down: the ground
    assert np.allclose(bg[4], SKY[1] + (SKY[0] - SKY[1]) * np.sqrt(0.8))


def test_raw_density_inverts_the_activation():
    sigma = np.geomspace(1e-6, 1e4, 200)
    assert np.allclose(density(raw_density(sigma)), sigma, rtol=1e-9, atol=0)
    assert np.isfinite(raw_density(sigma)).all()


def test_free_space_counts_the_air_rays_cross_and_not_the_surface_they_end_on():
    rng = np.random.default_rng(5)
    n = (11, 9, 7)  # vertices 0.1 m apart over LO..HI
    grid = np.zeros((*n, 4), np.float32)
    grid[..., 0] = raw_density(0.5)  # thin haze everywhere
    grid[:, :, :2, 0] = raw_density(400.0)  # an opaque floor up to z = 0.1 m
    occ = np.ones((10, 8, 6), np.bool_)
    origins = np.column_stack([rng.uniform(0.2, 0.8, 200), rng.uniform(0.2, 0.6, 200), np.full(200, 0.9)])
    dirs = np.tile([0.0, 0.0, -1.0], (200, 1))
    grads = np.zeros(grid.shape, np.float32)
    free = np.zeros((2, *n), np.uint16)
    out = [np.zeros((200, 3)), np.zeros(200), np.zeros(200), np.zeros((0, 3)), np.zeros((0, 3))]
    vk.train_rays(origins, dirs, rng.uniform(0, 1, 200), np.full((200, 3), 0.5), np.zeros(200), np.ones(200),
                  np.zeros(200), np.zeros(3), grid, occ, 1, LO, HI, STEP, *SKY, 2, grads, np.zeros(n, np.uint8),
                  np.zeros(sk.brick_shape(n), np.uint8), False, *out, free)
    counts = free.sum(0)
    assert counts[:, :, 4:].sum() > 1000  # the haze the rays crossed on their way down
    assert counts[:, :, :2].sum() == 0  # not the floor they ended on
    assert counts[0].sum() == 0 and counts[:, 0].sum() == 0  # nor air no ray crossed
