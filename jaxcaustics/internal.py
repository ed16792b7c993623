"""The semi-private surface of jaxcaustics: the helpers that the ``inverse`` package, the
examples and the command-line plugins build on, besides the public names of ``jaxcaustics``.

``inverse`` imports only ``jaxcaustics`` (public) and ``jaxcaustics.internal`` (this module),
never a ``jaxcaustics._private`` module, and ``jaxcaustics`` never imports ``inverse``. These
names are kept working for ``inverse``; they are not promised to users the way the public
names are (they may change with it).

- Compile cache and memory budget: :func:`enable_compile_cache` (jaxcaustics/_cache.py),
  :func:`check_memory_budget`, :func:`render_bytes` (jaxcaustics/_budget.py).
- Rendering without host callbacks: :func:`render_core` with ``checks=False`` returns the
  model's refusals as ``RenderResult.refused`` flags (a program with an ``eqx.error_if`` host
  callback is never written to JAX's persistent cache); :func:`raise_refused` turns the flags
  into the ValueError that :func:`jaxcaustics.render` raises.
- Sampling: :func:`spectral_sample` (band-limited interpolation of a periodic field and its
  exact slopes), :func:`bounded_sample` (4th-order differences and cubic convolution).
- Built-in scenes: :func:`default_waves` (the default scene: 6 waves on a 1 m square),
  :func:`random_waves`, ``DEFAULT_SIZE``, ``DEFAULT_DEPTH``.
- Vortices: ``GRAVITY`` (m/s²), ``MODELS`` (the vortex profiles), :func:`lamb_oseen_profile`.
- Files and pictures: :func:`load_npy`, :func:`load_heights`, :func:`tone_map`, :func:`to_png`,
  :func:`png_bytes`; for commands: :func:`check_output` (an output path, checked before any
  work) and :func:`write_files` (all files or none).
- Argument checks (``jaxcaustics/_checks.py``; ValueErrors that name the argument; value
  checks fire on concrete values only): :func:`concrete`, :func:`check_positive`,
  :func:`check_positive_number`, :func:`check_length`, :func:`check_integer`,
  :func:`check_choice`, :func:`check_vector`, :func:`check_float_dtype`, :func:`check_array`,
  :func:`check_image`, :func:`parse_floats`.
"""

from ._checks import array as check_array
from ._checks import choice as check_choice
from ._checks import comma_floats as parse_floats
from ._checks import concrete as concrete
from ._checks import float_dtype as check_float_dtype
from ._checks import image as check_image
from ._checks import integer as check_integer
from ._checks import positive as check_positive
from ._checks import positive_number as check_positive_number
from ._checks import vector as check_vector
from ._checks import length as check_length
from ._io import check_output as check_output
from ._io import load_heights as load_heights
from ._io import load_npy as load_npy
from ._io import png_bytes as png_bytes
from ._io import to_png as to_png
from ._io import tone_map as tone_map
from ._io import write_files as write_files
from ._scenes import DEFAULT_DEPTH as DEFAULT_DEPTH
from ._scenes import DEFAULT_SIZE as DEFAULT_SIZE
from ._scenes import default_waves as default_waves
from ._scenes import random_waves as random_waves
from ._surfaces import bounded_sample as bounded_sample
from ._surfaces import spectral_sample as spectral_sample
from ._vortex import GRAVITY as GRAVITY
from ._vortex import MODELS as MODELS
from ._vortex import lamb_oseen_profile as lamb_oseen_profile

from ._bench import cpu_model as cpu_model  # noqa: E402
from ._budget import check as check_memory_budget  # noqa: E402
from ._budget import render_bytes as render_bytes  # noqa: E402
from ._cache import enable_compile_cache as enable_compile_cache  # noqa: E402
from ._api import raise_refused as raise_refused  # noqa: E402
from ._maps import render_core as render_core  # noqa: E402

__all__ = [
    "check_memory_budget",
    "cpu_model",
    "enable_compile_cache",
    "render_bytes",
    "raise_refused",
    "render_core",
    "DEFAULT_DEPTH",
    "DEFAULT_SIZE",
    "GRAVITY",
    "MODELS",
    "bounded_sample",
    "check_array",
    "check_choice",
    "check_float_dtype",
    "check_image",
    "check_integer",
    "check_length",
    "check_output",
    "check_positive",
    "check_positive_number",
    "check_vector",
    "concrete",
    "default_waves",
    "lamb_oseen_profile",
    "load_heights",
    "load_npy",
    "parse_floats",
    "png_bytes",
    "random_waves",
    "spectral_sample",
    "to_png",
    "tone_map",
    "write_files",
]
