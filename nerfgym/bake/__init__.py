"""The bake stage: a fitted run's field frozen into a scene folder (:mod:`nerfgym.scene_folder`) the env loads.

``volumetric.py`` quantises the raw grid (``volumetric.npz``), ``surface.py`` turns it into opaque cells
(``surface.npz``) coloured by ``colours.py``, ``config.py`` holds the surface bake's options and ``run.py`` the
whole ``nerfgym bake`` stage.
"""

from nerfgym.bake.colours import fit_colours, street_poses, street_views
from nerfgym.bake.config import SurfaceBakeConfig
from nerfgym.bake.run import bake_run
from nerfgym.bake.surface import bake_surface
from nerfgym.bake.volumetric import bake_volumetric

__all__ = ["SurfaceBakeConfig", "bake_run", "bake_surface", "bake_volumetric", "fit_colours", "street_poses",
           "street_views"]
