"""inverse: recovering water surfaces from caustic images (builds on jaxcaustics)."""

from ._fit import FitResult as FitResult
from ._fit import fit_heights as fit_heights
from ._forward import Scene as Scene
from ._forward import forward_map as forward_map
from ._linear import discrepancy_weight as discrepancy_weight
from ._linear import linear_heights as linear_heights
from ._objective import Camera as Camera
from ._objective import Prior as Prior
from ._objective import Problem as Problem
from ._objective import blur_matrix as blur_matrix
from ._objective import gain_offset as gain_offset
from ._objective import loss as loss
from ._objective import projected_residual as projected_residual
from ._objective import residuals as residuals
from ._objective import smoothness as smoothness
from ._params import Fourier as Fourier
from ._params import Grid as Grid
from ._params import PoissonGrid as PoissonGrid
from ._params import Upsampled as Upsampled
from ._photo import Observation as Observation
from ._photo import image_metrics as image_metrics
from ._photo import load_observation as load_observation
from ._photo import relative_rmse as relative_rmse
from ._video import VideoFitResult as VideoFitResult
from ._video import fit_video as fit_video
from ._video import fit_water_depth as fit_water_depth
from .vortex import fit_vortex as fit_vortex

__all__ = [
    "Camera",
    "FitResult",
    "Fourier",
    "Grid",
    "Observation",
    "PoissonGrid",
    "Prior",
    "Problem",
    "Scene",
    "Upsampled",
    "VideoFitResult",
    "blur_matrix",
    "discrepancy_weight",
    "fit_heights",
    "fit_video",
    "fit_vortex",
    "fit_water_depth",
    "forward_map",
    "gain_offset",
    "image_metrics",
    "linear_heights",
    "load_observation",
    "loss",
    "projected_residual",
    "relative_rmse",
    "residuals",
    "smoothness",
]
