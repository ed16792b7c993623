"""The pipeline's interfaces: abstract bases in equinox's abstract/final pattern (as lineax
and optimistix use it). A concrete class subclasses one of them and implements its abstract
methods; the renderer relies on nothing else, and refuses (ValueError) what is not one.

- :class:`AbstractSurface`: the water surface, sampled as a node grid of heights and slopes
  (:class:`jaxcaustics.MeshSample`): :class:`HeightField`, :class:`SineWaves`,
  :class:`GaussianBump`, :class:`Vortices`.
- :class:`AbstractLight`: where the light at a point comes from and how strong it is there:
  :class:`Sun`, :class:`PointLight`.
- :class:`AbstractReceiver`: a diffuse surface under the water that carries a caustic map:
  :class:`Floor`.
- :class:`AbstractOccluder`: an opaque body that casts a shadow: :class:`Box`, :class:`Cylinder`.
- :class:`AbstractSpecularPatch`: a parametric mirror that need not be a height field, sampled
  on a ``(u, v)`` node grid of points and exact normals: :class:`CylinderWall`,
  :class:`PlaneMirror` (:func:`jaxcaustics.reflection_map`).
"""

from __future__ import annotations

import abc

import equinox as eqx


class AbstractSurface(eqx.Module):
    """A water surface. (Its ``resolution``, the base node count per side of its mesh, is a
    static field or property; the memory budget reads it.)"""

    @abc.abstractmethod
    def mesh(self, oversample: int = 1):
        """The surface on its node grid, refined ``oversample`` times: a ``MeshSample``
        (heights in m and their slopes at the nodes, docs/design.md grid convention)."""


class AbstractLight(eqx.Module):
    """A light above the water."""

    @abc.abstractmethod
    def rays_xyz(self, x, y, z):
        """At the points ``(x, y, z)`` (m, arrays of one shape): the unit directions of travel
        (a list of the three components, arrays or scalars) and the irradiance normal to them
        (W/m²)."""


class AbstractReceiver(eqx.Module):
    """A diffuse receiver: rays that reach it deposit their light on its map (mean irradiance
    per pixel, W/m²). (Its ``resolution``, pixels per side of its map, is a static field.)"""

    @abc.abstractmethod
    def hits(self, mesh, ray):
        """Where the refracted ``ray`` (a list of the three components of each node's unit
        direction) from every node of ``mesh`` meets this receiver (see
        :func:`jaxcaustics._receivers.floor_hits` for the returned fields)."""

    @abc.abstractmethod
    def nodes(self, mesh, hits):
        """The nodes' points on this receiver, in its map's pixels (a
        :class:`jaxcaustics._receivers.NodePixels`)."""


class AbstractOccluder(eqx.Module):
    """An opaque convex body. Above the water (between the light and the surface) it shadows
    the beams before they enter the water (Watt's case (i)); under it, the refracted rays (case
    (ii)). Bodies under the water, across it or with others also give their static ``level``
    and ``z_range()``, ``support(nx, ny, nz, cut_lo, cut_hi)`` and ``normals(mx, my, cut)``
    (:mod:`jaxcaustics._shadows_under`: :class:`Box`, :class:`Cylinder`)."""

    @abc.abstractmethod
    def bottom(self):
        """Its lowest height (m)."""

    @abc.abstractmethod
    def shadow_polygon(self, s):
        """Its shadow along the unit direction ``s`` (3 components, ``s_z < 0``) on the plane
        ``z = 0``: the vertices ``(k, 2)`` (m) of a convex polygon, counter-clockwise."""


class AbstractSpecularPatch(eqx.Module):
    """A parametric specular patch ``P(u, v)`` (a mirror that need not be a height field). (Its
    ``resolution``, ``(nodes along u, nodes along v)``, is a static field; the memory budget
    reads it.)"""

    @abc.abstractmethod
    def sample(self):
        """The patch on its node grid: ``(points, normals)``, each ``(n_v, n_u, 3)`` (row = v,
        column = u; metres, and unit normals on the side that reflects)."""

    @abc.abstractmethod
    def clearance(self, points, directions, lengths):
        """How clear the segments ``points + t directions``, ``0 < t < lengths`` (``(..., 3)``
        points on the patch, unit directions; ``lengths`` in m, or None: rays) are of the patch:
        a signed length (m, shape ``(...)``), positive where a segment does not meet the patch
        again, negative where it does, continuous across the boundary between the two (beams
        are cut at its zero, interpolated linearly)."""
