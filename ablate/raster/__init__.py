"""Scene -> ego-centred top-down rasters (ChauffeurNet's 17 channels) and targets. The configuration and the
channel names import alone; the renderer (OpenCV) loads when one of its names is first used."""

from ablate.raster.channels import CHANNELS, TARGETS, channel_indices, channel_names, composite, target_names
from ablate.raster.config import RasterConfig

_RENDER = ("Raster", "Renderer", "ego_matrix", "to_ego_frame")  # render() itself: ablate.raster.render.render (a
# package attribute named like its submodule would be the module once anything imports the submodule)
__all__ = ["CHANNELS", "TARGETS", "RasterConfig", "channel_indices", "channel_names", "composite", "target_names", *_RENDER]


def __getattr__(name: str):
    if name in _RENDER:
        import importlib

        module = importlib.import_module("ablate.raster.render")
        globals().update({n: getattr(module, n) for n in _RENDER})
        return globals()[name]
    raise AttributeError(f"module 'ablate.raster' has no attribute {name!r}")
