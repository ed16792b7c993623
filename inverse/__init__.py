"""inverse: recovering water surfaces from caustic images (builds on jaxcaustics)."""

from .vortex import fit_vortex as fit_vortex

__all__ = ["fit_vortex"]
