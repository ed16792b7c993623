"""Argument checks of the fits: the shared ones of :mod:`jaxcaustics.internal` (one module,
``jaxcaustics/_checks.py``, for the library, the fits and the command line), under the names
the fits use. ValueErrors name the argument."""

from jaxcaustics.internal import check_image as check_image
from jaxcaustics.internal import check_positive_number as check_scalar

__all__ = ["check_image", "check_scalar"]
