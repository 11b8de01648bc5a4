"""Scene -> ego-centred top-down rasters (ChauffeurNet's 17 channels) and targets."""

from ablate.raster.channels import (
                                    CHANNELS,
                                    TARGETS,
                                    RasterConfig,
                                    channel_indices,
                                    channel_names,
                                    composite,
                                    target_names,
)
from ablate.raster.render import Raster, Renderer, ego_matrix, render, to_ego_frame

__all__ = ["CHANNELS", "TARGETS", "Raster", "RasterConfig", "Renderer", "channel_indices", "channel_names", "composite",
           "ego_matrix", "render", "target_names", "to_ego_frame"]
