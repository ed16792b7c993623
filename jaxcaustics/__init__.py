"""jaxcaustics: differentiable water caustics by backward beam tracing (Watt 1990)."""

from ._alloc import keep_freed_memory as keep_freed_memory

keep_freed_memory()  # before any JAX computation: XLA's temporaries reuse heap memory (see _alloc)
from ._api import caustic_map as caustic_map
from ._api import caustic_maps as caustic_maps
from ._optics import fresnel_transmittance as fresnel_transmittance
from ._optics import reflect as reflect
from ._optics import refract as refract
from ._maps import RenderResult as RenderResult
from ._api import render as render
from ._scene import Floor as Floor
from ._scene import Scene as Scene
from ._receivers import Rect as Rect
from ._shadows import Box as Box
from ._shadows_under import Cylinder as Cylinder
from ._mirror import CylinderWall as CylinderWall
from ._mirror import PlaneMirror as PlaneMirror
from ._mirror import ReflectionResult as ReflectionResult
from ._mirror import reflection_map as reflection_map
from ._mirror import reflection_render as reflection_render
from ._receivers import pool as pool
from ._scene import PointLight as PointLight
from ._scene import Sun as Sun
from ._scene import Water as Water
from ._layers import Layer as Layer
from ._surfaces import GaussianBump as GaussianBump
from ._surfaces import HeightField as HeightField
from ._surfaces import MeshSample as MeshSample
from ._surfaces import SineWaves as SineWaves
from ._vortex import RankineShadow as RankineShadow
from ._vortex import Vortices as Vortices
from ._vortex import dissipating_core_radius as dissipating_core_radius
from ._vortex import rankine_shadow as rankine_shadow
from ._vortex import rankine_shadow_exact as rankine_shadow_exact
from ._ocean import Ocean as Ocean
from ._tiles import render_tiled as render_tiled
from ._waves import SineSeries as SineSeries
from ._waves import caustic_frames as caustic_frames
from ._waves import dispersion as dispersion
from ._spectrum import caustic_map_spectral as caustic_map_spectral
from ._spectrum import caustic_rgb as caustic_rgb
from ._spectrum import cie1931_cmf as cie1931_cmf
from ._spectrum import pure_water_absorption as pure_water_absorption
from ._spectrum import srgb_weights as srgb_weights
from ._spectrum import water_index as water_index
from ._spectrum import xyz_to_linear_srgb as xyz_to_linear_srgb

__all__ = [
    "caustic_map",
    "caustic_maps",
    "Scene",
    "Rect",
    "Box",
    "Cylinder",
    "pool",
    "CylinderWall",
    "PlaneMirror",
    "ReflectionResult",
    "reflection_map",
    "reflection_render",
    "caustic_map_spectral",
    "caustic_rgb",
    "keep_freed_memory",
    "render",
    "render_tiled",
    "RenderResult",
    "Floor",
    "PointLight",
    "Sun",
    "Water",
    "Layer",
    "GaussianBump",
    "HeightField",
    "MeshSample",
    "SineWaves",
    "RankineShadow",
    "Vortices",
    "dissipating_core_radius",
    "rankine_shadow",
    "rankine_shadow_exact",
    "Ocean",
    "SineSeries",
    "caustic_frames",
    "dispersion",
    "fresnel_transmittance",
    "reflect",
    "refract",
    "water_index",
    "cie1931_cmf",
    "xyz_to_linear_srgb",
    "srgb_weights",
    "pure_water_absorption",
]
