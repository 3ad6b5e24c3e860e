"""The CPU default field: a dense density + RGB voxel grid, coarse to fine, trained by fused kernels."""

from __future__ import annotations

import numpy as np

from nerfgym.field import grid_kernels as gk
from nerfgym.field import sparse_kernels as sk
from nerfgym.field import voxel_kernels as vk
from nerfgym.field.config import FieldConfig
from nerfgym.field.profile import StepProfile, timed
from nerfgym.grid import SOLID, grid_shape, raw_density
from nerfgym.scale import at_scale

LR = 0.1  # Adam's learning rate at step 0 unless FieldConfig.lr says otherwise
OCC_DIV = 1 << sk.BRICK_SHIFT  # voxels per occupancy cell along each axis: a brick's
CLEAR_EVERY = 64  # steps between clearings of the air, in the finest stage


class VoxelField:
    """Density and colour at the vertices of a grid spanning the scene box.

    box: (2, 3), the scene box's min and max corners (world frame). Lengths here are in scene units, as
    :class:`~nerfgym.field.units.SceneUnits` hands them in (metres at scale 1), and densities per scene unit;
    ``config``'s options that follow the scale are read at scale 1 where left None.
    """

    def __init__(self, config: FieldConfig, box: np.ndarray, background_ground: np.ndarray) -> None:
        self.config = config = at_scale(config, 1.0)
        self.lr = config.lr or LR
        self.box = np.asarray(box, dtype=np.float64)
        self.background = (np.asarray(config.sky_zenith, np.float64), np.asarray(config.sky_horizon, np.float64),
                           np.asarray(background_ground, np.float64))
        self.stage = 0
        self._allocate(self._shape(config.resolution >> config.coarse_stages))
        self.step = 0
        self.profile: StepProfile | None = None  # set by the trainer to time each part of a step

    # -- grid bookkeeping ----------------------------------------------------------------------------
    def _shape(self, resolution: int) -> tuple[int, int, int]:
        return grid_shape(self.box, resolution)

    def _allocate(self, shape: tuple[int, int, int], grid: np.ndarray | None = None) -> None:
        if grid is None:  # nearly empty space at first: what no ray ever reaches stays empty (no haze)
            grid = np.zeros((*shape, 4), np.float32)
            grid[..., 0] = self.config.initial_density
        self.grid = np.ascontiguousarray(grid, np.float32)
        self._ema = self.grid.copy()  # the moving average, lazy per vertex (sparse_kernels): read it as self.ema
        self.ema_k = np.zeros(shape, np.int32)  # the average's updates each vertex holds
        self.ema_count = 0  # the updates the dense average would have made
        self._ema_read = -1  # the step at which the average was last brought up to date everywhere
        # Adam's moments and the backward pass's buffers, made by the first step (a field loaded to render needs none)
        self.m: np.ndarray | None = None
        self.v: np.ndarray | None = None
        self.grads: np.ndarray | None = None
        self.changed = np.ones(sk.brick_shape(shape), np.bool_)  # the bricks changed since the occupancy's update
        self.occ_raw = np.ones(tuple((n - 2) // OCC_DIV + 1 for n in shape), np.bool_)  # all occupied at first
        self.occ = self.occ_raw.copy()  # dilated
        self._no_free = np.zeros((self.config.threads, 0, 0, 0), np.uint16)
        final = self.config.free_space > 0 and shape == self._shape(self.config.resolution)
        self.free = np.zeros((self.config.threads, *shape), np.uint16) if final else self._no_free

    def _training_buffers(self) -> None:
        """Make Adam's moments (zero, unless a checkpoint gave them) and the backward pass's gradient buffer, the
        vertices' marks and their bricks', the first time a step needs them."""
        shape = self.grid.shape[:3]
        if self.m is None or self.v is None:
            self.m, self.v = np.zeros_like(self.grid), np.zeros_like(self.grid)
        if self.grads is None:
            self.grads = np.zeros_like(self.grid)
            self.mark = np.zeros(shape, np.uint8)
            self.bricks = np.zeros(sk.brick_shape(shape), np.uint8)  # the bricks of the marked vertices

    @property
    def ema(self) -> np.ndarray:
        """The weights' exponential moving average (nx, ny, nz, 4), up to date (evaluation and the bake read it)."""
        if self._ema_read != self.step:  # no step since changed the grid: nothing to catch up
            sk.ema_catch_up(self.grid, self._ema, self.ema_k, self.ema_count, self._keep)
            self._ema_read = self.step
        return self._ema

    @ema.setter
    def ema(self, value: np.ndarray) -> None:
        self._ema = np.ascontiguousarray(value, np.float32)
        self.ema_k[:] = self.ema_count

    @property
    def _keep(self) -> float:
        """What one update of the moving average keeps of it."""
        return self.config.ema_decay ** self.config.ema_every

    @property
    def voxel_size(self) -> float:
        """Smallest vertex spacing [m]."""
        return float(((self.box[1] - self.box[0]) / (np.array(self.grid.shape[:3]) - 1)).min())

    @property
    def step_size(self) -> float:
        """Distance between samples along a ray [m]: the voxel over ``samples_per_voxel``."""
        return self.voxel_size / self.config.samples_per_voxel

    def upsample(self) -> None:
        """Double the resolution: trilinear resampling of the grid (and its EMA); Adam restarts."""
        import torch
        import torch.nn.functional as F

        self.stage += 1
        shape = self._shape(self.config.resolution >> (self.config.coarse_stages - self.stage))
        def resize(a: np.ndarray) -> np.ndarray:
            t = torch.from_numpy(a).permute(3, 0, 1, 2)[None]
            return F.interpolate(t, size=shape, mode="trilinear", align_corners=True)[0].permute(1, 2, 3, 0).numpy()

        ema = resize(self.ema)
        self._allocate(shape, resize(self.grid))
        self.ema[:] = ema
        self.update_occupancy()

    def clear_air(self) -> int:
        """Empty the air (grid and EMA): density under haze_threshold above each column's topmost surface
        goes back to initial_density. Returns how many vertices it cleared.

        Aerial views barely see a thin haze over the ground; street views look through metres of it.
        Done during the fit, so that the unbaked field and its bake agree, and the bake's rays leap.
        """
        cfg = self.config
        solid, haze = raw_density(SOLID), raw_density(cfg.haze_threshold)
        self.changed[:] = True
        return sum(int(gk.clear_air(g, solid, haze, cfg.initial_density)) for g in (self.grid, self.ema))

    def fill_interiors(self) -> int:
        """Make solid (grid and EMA) what lies under each column's topmost surface where that is a roof: at
        least solid_interiors above the ground, in a raised area of roof_min_area or more (a floater or a
        tree's crown is smaller, and is left as it is). Its density rises to the column's densest. Returns how
        many vertices it raised.

        Aerial views see roofs well and walls obliquely; a street view looks at the walls, which a field
        fitted to aerial views leaves half transparent.
        """
        from scipy.ndimage import label

        cfg, solid = self.config, raw_density(SOLID)
        cell = (self.box[1] - self.box[0]) / (np.array(self.grid.shape[:3]) - 1)
        ground = int(round(-self.box[0, 2] / cell[2]))  # the vertex at z = 0
        raised = gk.column_tops(self.grid, solid) >= ground + int(np.ceil(cfg.solid_interiors / cell[2]))
        areas, n = label(raised, np.ones((3, 3), bool))
        size = np.bincount(areas.ravel(), minlength=n + 1) * cell[0] * cell[1]  # [m^2] per raised area
        roofs = (size >= cfg.roof_min_area)[areas] & raised
        self.changed[:] = True
        return sum(int(gk.fill_interiors(g, solid, ground, roofs)) for g in (self.grid, self.ema))

    def carve_free_space(self) -> int:
        """Empty (grid and EMA) the vertices that free_space or more training rays crossed unblocked since the last
        carving (:func:`voxel_kernels._march` counts them), and restart the counts. Returns how many it emptied.

        A ray that ends on a surface has crossed free space on its way there; a vertex many rays cross with their
        transmittance still high holds haze or a floater that the views do not need.
        """
        carve = self.free.sum(0, dtype=np.int64) >= self.config.free_space
        self.free[:] = 0
        floor = np.float32(self.config.initial_density)
        self.changed[:] = True
        n = 0
        for g in (self.grid, self.ema):
            n += int((g[..., 0][carve] > floor).sum())
            g[..., 0][carve] = np.minimum(g[..., 0][carve], floor)
        return n

    def load_grid(self, grid: np.ndarray, ema: np.ndarray) -> None:
        """Hold ``grid`` and ``ema`` (raw, at the finest stage's shape) as the weights and their average, with Adam
        afresh: a grid fitted elsewhere (the tiles a tiled fit stitches, :mod:`nerfgym.field.tiles`)."""
        shape = (*self._shape(self.config.resolution), 4)
        if grid.shape != shape or ema.shape != shape:
            raise ValueError(f"VoxelField.load_grid: grids of {shape} expected, got {grid.shape} and {ema.shape}")
        self.stage = self.config.coarse_stages
        self._allocate(grid.shape[:3], grid)
        self.ema = ema
        self.update_occupancy()

    def update_occupancy(self) -> None:
        """The occupancy grid, recomputed where the bricks changed since its last update, and dilated by one cell so
        that surfaces can still grow into their neighbourhood."""
        sk.occupancy(self.grid, self.occ_raw, self.occ, self.changed, OCC_DIV,
                     raw_density(self.config.occupancy_threshold))
        self.changed[:] = False

    # -- the interface the trainer uses ----------------------------------------------------------------
    def train_step(self, origins, dirs, jitter, target_rgb, target_depth, w_rgb, w_depth, lr_scale, ray_grads):
        """One Adam step on a batch of rays (see :func:`voxel_kernels.train_rays`).

        Returns rgb (R, 3), loss (R,), dL/d(origin) (R, 3) and dL/d(direction) (R, 3) (zeros unless
        ``ray_grads``).
        """
        self.step += 1
        self._training_buffers()
        cfg = self.config
        n = len(origins)
        rgb, depth, loss = np.empty((n, 3)), np.empty(n), np.empty(n)
        g_o, g_d = np.zeros((n, 3)), np.zeros((n, 3))
        counting = cfg.free_space > 0 and self.stage == cfg.coarse_stages
        free = self.free if counting else self._no_free
        # the loss's priors (voxel_kernels._march): sparsity, and the prior rays' line of sight with its margin
        priors = np.array([cfg.sparsity, cfg.road_prior_free, 2 * self.voxel_size])
        with timed(self.profile, "kernel"):
            vk.train_rays(origins, dirs, jitter, target_rgb, target_depth, w_rgb, w_depth, priors, self.grid,
                          self.occ, OCC_DIV,
                          self.box[0], self.box[1], self.step_size, *self.background, cfg.threads, self.grads,
                          self.mark, self.bricks, ray_grads, rgb, depth, loss, g_o, g_d, free)
        with timed(self.profile, "gather"):
            touched, bricks = sk.take_marked(self.mark, self.bricks)
            self.changed.reshape(-1)[bricks] = True
        with timed(self.profile, "optimiser"):  # and the moving average of the vertices it changes, before it does
            lr = np.full(4, self.lr * lr_scale)
            tv = np.array([cfg.tv_density] + [cfg.tv_colour] * 3)
            sk.adam_step(self.grid, self.m, self.v, self.grads, touched, lr, cfg.betas[0], cfg.betas[1], 1e-8,
                         self.step, tv, self._ema, self.ema_k, self.ema_count, self._keep)
        if self.step % cfg.ema_every == 0:
            self.ema_count += 1  # an update of the average, made where it is next read (sparse_kernels)
        with timed(self.profile, "upkeep"):
            self._upkeep(counting)
        return rgb, loss, g_o, g_d

    def _upkeep(self, counting: bool) -> None:
        """The occupancy grid, the clearings of the finest stage and the upsampling, each on its schedule."""
        cfg = self.config
        if self.step % cfg.occupancy_every == 0 and self.step >= cfg.occupancy_warmup:
            self.update_occupancy()
        if self.stage == cfg.coarse_stages and self.step % CLEAR_EVERY == 0:
            if cfg.solid_interiors > 0:
                self.fill_interiors()
            if cfg.haze_threshold > 0:
                self.clear_air()
            if counting:
                self.carve_free_space()
        if self.stage < cfg.coarse_stages and self.step >= cfg.upsample_steps[self.stage]:
            self.upsample()

    def ray_gradients(self, origins, dirs, jitter, target_rgb, target_depth, w_rgb, w_depth):
        """dL/d(origin), dL/d(direction) (R, 3) of a batch, with the grid left unchanged."""
        self._training_buffers()
        n = len(origins)
        rgb, depth, loss = np.empty((n, 3)), np.empty(n), np.empty(n)
        g_o, g_d = np.zeros((n, 3)), np.zeros((n, 3))
        vk.train_rays(origins, dirs, jitter, target_rgb, target_depth, w_rgb, w_depth, np.zeros(3), self.ema, self.occ,
                      OCC_DIV, self.box[0], self.box[1], self.step_size, *self.background, self.config.threads,
                      self.grads, self.mark, self.bricks, True, rgb, depth, loss, g_o, g_d, self._no_free)
        touched, _ = sk.take_marked(self.mark, self.bricks)
        self.grads.reshape(-1, 4)[touched] = 0.0
        return g_o, g_d

    def render(self, origins: np.ndarray, dirs: np.ndarray, use_ema: bool = True):
        """origins, dirs: (R, 3), unit dirs. Returns rgb (R, 3), ray distance (R,) [m], opacity (R,)."""
        grid = self.ema if use_ema else self.grid
        n = len(origins)
        rgb, depth, acc = np.empty((n, 3)), np.empty(n), np.empty(n)
        vk.render_rays(np.ascontiguousarray(origins, np.float64), np.ascontiguousarray(dirs, np.float64),
                       np.full(n, 0.5), grid, self.occ, OCC_DIV, self.box[0], self.box[1], self.step_size,
                       *self.background, rgb, depth, acc)
        return rgb, depth, acc

    def raw_grid(self) -> tuple[np.ndarray, float]:
        """What a bake freezes: the EMA weights' raw grid (nx, ny, nz, 4) and the sample step [m]."""
        return self.ema, self.step_size

    def state(self) -> dict[str, np.ndarray]:
        """Everything needed to resume training, as arrays."""
        m, v = (self.m, self.v) if self.m is not None and self.v is not None else (np.zeros_like(self.grid),) * 2
        # the average as it is kept (lazy), so that a resumed fit goes on exactly as one never stopped
        return {"grid": self.grid, "ema": self._ema, "ema_k": self.ema_k, "m": m, "v": v, "occ": self.occ,
                "meta": np.array([self.step, self.stage, self.ema_count])}

    def load_state(self, state: dict[str, np.ndarray]) -> None:
        meta = [int(x) for x in state["meta"]]
        self.step, self.stage = meta[:2]
        self._allocate(state["grid"].shape[:3], state["grid"])
        self._ema, self.occ = np.ascontiguousarray(state["ema"]), np.ascontiguousarray(state["occ"])
        if "m" in state:  # else (a field loaded to render, not to train on) Adam starts afresh if it ever steps
            self.m, self.v = np.ascontiguousarray(state["m"]), np.ascontiguousarray(state["v"])
        if "ema_k" in state:  # else a checkpoint from before the lazy average: its average is up to date
            self.ema_count, k = meta[2], state["ema_k"]
            if k.shape != self.grid.shape[:3]:  # counted per brick (checkpoints before 2026-12-25): its vertices'
                for axis, n in enumerate(self.grid.shape[:3]):
                    k = np.repeat(k, 1 << sk.BRICK_SHIFT, axis).take(range(n), axis)
            self.ema_k = np.ascontiguousarray(k, np.int32)
