"""Caustic envelope math (Watt 1990, "Caustics"): foci, sheets, plane sections, folds and cusps.

A transmitted ray field ``p(u, v, s) = P(u, v) + s r(u, v)`` focuses where
``[p_u, p_v, p_s] = 0``:

    s^2 det[r_u, r_v, r] + s (det[P_u, r_v, r] + det[r_u, P_v, r]) + det[P_u, P_v, r] = 0,

two foci per ray, tracing two caustic sheets. On a plane ``z = -depth`` the same quadratic is
the Jacobian of the surface -> plane map, ``J = (a sigma^2 + b sigma + c) / r_z``, so the
irradiance ``E0 |N·L| T / |J|`` diverges exactly where a sheet crosses the plane.

Units: metres; directions are of travel; grids follow docs/design.md (row = y or v, column = x or
u). See the README section "Caustic envelope math" and ``examples/envelope_*.py``.
"""

from ._envelope_foci import (
    RayField,
    focal_coefficients,
    focal_distances,
    focal_roots,
    height_function_rays,
    ray_field_from_function,
    ray_field_from_grid,
    surface_ray_field,
)
from ._envelope_sections import (
    CausticCurve,
    Section,
    caustic_section,
    critical_curves,
    plane_irradiance,
    plane_jacobian,
    plane_map,
)

__all__ = [
    "CausticCurve",
    "RayField",
    "Section",
    "caustic_section",
    "critical_curves",
    "focal_coefficients",
    "focal_distances",
    "focal_roots",
    "height_function_rays",
    "plane_irradiance",
    "plane_jacobian",
    "plane_map",
    "ray_field_from_function",
    "ray_field_from_grid",
    "surface_ray_field",
]
