"""Planar geometry of the flexure P joint and the 4-PP stage, meshed with gmsh.

The layout follows the reading of the compliance-matrix model
(:mod:`stagectl.stages.flexure_xy.mechanisms`):

* a **double four-bar P joint** (working direction ``x`` of its own frame) is a moving
  block ``|x| <= d + (2r + t)/2, |y| <= a`` with four hinge-link-hinge chains at
  ``x = +-d`` reaching from ``|y| = a`` to ``|y| = a + 4r + l``; every chain is a strip
  ``2r + t`` wide whose two right-circular notches (radius ``r``, minimum thickness
  ``t``) sit at its ends, tangent to the bodies they join;
* **limb A** (on the ``-y`` side of the platform): the vertical P joint (working along
  ``y``) has its centre at ``(0, -vertical_joint_offset)``; its moving block is the
  driving block E, pushed along ``+y`` by the PZT on its lower face, and its outer
  chains end on clamped frame bars.  The transverse P joint (working along ``x``) has
  its centre at ``(0, -transverse_joint_offset)``; its moving block rides on E through
  a stem between the lower chains, and its outer chains end on the platform: the joint
  sits in a pocket cut into the platform, whose rim passes between the two joints;
* limbs B, C, D are limb A turned by 90, 180 and 270 degrees; the X PZT pushes limb
  B's driving block along ``-x``;
* the platform is a cross reaching out to the rims, its arms ``platform_wall`` wider
  than the pockets on each side (an assumed dimension that sets the platform mass).

Clearances between bodies are :data:`CLEARANCE`.  Built internally in millimetres (the OpenCASCADE
tolerances suit that scale); :class:`FeaMesh` holds SI coordinates.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ....errors import StagectlInputError
from ..params import FlexureGeometry

__all__ = ["Notch", "Layout", "FeaMesh", "p_joint_layout", "double_parallelogram_layout",
           "limb_layout", "stage_layout", "check_geometry",
           "cantilever_layout", "notch_hinge_layout", "mesh_layout", "CLEARANCE",
           "FIXED_BAR_WIDTH"]

#: Gap between neighbouring bodies (wire-EDM slot) [mm].
CLEARANCE = 0.5
#: Width of the clamped frame bars at the ends of a P joint's outer chains [mm].
FIXED_BAR_WIDTH = 5.0
#: Thinnest platform rim between the two P joints of a limb the layout accepts [mm].
MIN_FRAME_BAR = 2.0


@dataclass(frozen=True)
class Notch:
    """One right-circular notch hinge (centre, chain axis, radius, thickness) [mm]."""

    centre: tuple[float, float]
    axis: tuple[float, float]
    r: float
    t: float

    def contains(self, pts: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """Points inside the notch block ``2r`` long and ``2r + t`` wide.

        Parameters
        ----------
        pts : ndarray (2, N)
            Points [mm].
        margin : float
            Grow the block by this much on every side [mm].
        """
        d = pts - np.asarray(self.centre)[:, None]
        u = np.asarray(self.axis)
        along = np.abs(u[0] * d[0] + u[1] * d[1])
        across = np.abs(-u[1] * d[0] + u[0] * d[1])
        return (along <= self.r + margin) & (across <= self.r + self.t / 2 + margin)


@dataclass
class Layout:
    """A planar part as solids to fuse, notches to cut and named regions [mm].

    Attributes
    ----------
    solids : list of (kind, data, cuts)
        ``("rect", (x0, y0, x1, y1), cuts)`` or ``("poly", [(x, y), ...], cuts)``;
        ``cuts`` are disks ``(xc, yc, r)`` or shapes ``(kind, data)`` cut from that
        solid only, before the fuse.
    notches : list of Notch
    regions : dict
        Name -> polygon [(x, y), ...] (bodies used for loads, measurements, masses).
    edges : dict
        Name -> ((x0, y0), (x1, y1)) segments on the boundary (loads, PZT contact).
    fixed : list of str
        Region names clamped in all directions.
    exclude : dict
        Name -> polygons taken out of that region (pockets).
    """

    solids: list = field(default_factory=list)
    notches: list = field(default_factory=list)
    regions: dict = field(default_factory=dict)
    edges: dict = field(default_factory=dict)
    fixed: list = field(default_factory=list)
    exclude: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)

    def add_rect(self, x0, y0, x1, y1, disks=(), region=None):
        """Add a rectangle solid.

        Parameters
        ----------
        x0, y0, x1, y1 : float
            Opposite corners [mm].
        disks : sequence
            Cuts made in this solid only (disks ``(xc, yc, r)`` or shapes).
        region : str, optional
            Also register the rectangle as a named region.
        """
        rect = (min(x0, x1), min(y0, y1), max(x0, x1), max(y0, y1))
        self.solids.append(("rect", rect, list(disks)))
        if region is not None:
            self.regions[region] = _rect_poly(rect)

    def transformed(self, angle_deg: int, suffix: str) -> "Layout":
        """This layout turned by a multiple of 90 degrees about the origin.

        Parameters
        ----------
        angle_deg : int
            0, 90, 180 or 270.
        suffix : str
            Appended to every region, edge and fixed name.
        """
        c, s = _cos_sin(angle_deg)
        out = self.mapped(lambda p: (c * p[0] - s * p[1], s * p[0] + c * p[1]), suffix)
        out.notches = [Notch(n.centre, (c * n.axis[0] - s * n.axis[1], s * n.axis[0] + c * n.axis[1]),
                             n.r, n.t) for n in out.notches]
        return out

    def mapped(self, f, suffix: str = "") -> "Layout":
        """This layout with every point moved by ``f``.

        Parameters
        ----------
        f : callable
            Maps a point ``(x, y)`` to its new place (a rotation by k * 90 deg or a shift;
            rectangles stay axis-aligned).
        suffix : str
            Appended to every name.
        """
        out = Layout()
        out.solids = [(*_map_shape(k, d, f), [_map_cut(ct, f) for ct in cuts])
                      for k, d, cuts in self.solids]
        out.notches = [Notch(f(n.centre), n.axis, n.r, n.t) for n in self.notches]
        out.regions = {k + suffix: [f(p) for p in v] for k, v in self.regions.items()}
        out.edges = {k + suffix: (f(a), f(b)) for k, (a, b) in self.edges.items()}
        out.fixed = [k + suffix for k in self.fixed]
        out.exclude = {k + suffix: [[f(p) for p in poly] for poly in v]
                       for k, v in self.exclude.items()}
        out.info = dict(self.info)
        return out

    def extend(self, other: "Layout") -> None:
        """Add another layout's solids, notches and names to this one.

        Parameters
        ----------
        other : Layout
        """
        self.solids += other.solids
        self.notches += other.notches
        self.regions.update(other.regions)
        self.edges.update(other.edges)
        self.fixed += other.fixed
        self.exclude.update(other.exclude)


def _cos_sin(angle_deg: int):
    k = int(round(angle_deg / 90.0)) % 4
    return ((1, 0), (0, 1), (-1, 0), (0, -1))[k]


def _rect_poly(rect):
    x0, y0, x1, y1 = rect
    return [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]


def _positive(name: str, value: float, key_prefix: str = "geometry.") -> None:
    if not (math.isfinite(value) and value > 0):
        raise StagectlInputError(f"{key_prefix}{name} = {value * 1e3:g} mm: the finite-element "
                                 f"geometry needs a positive length")


def check_geometry(g: FlexureGeometry) -> None:
    """Raise :class:`~stagectl.errors.StagectlInputError` if the stage outline cannot close.

    Parameters
    ----------
    g : FlexureGeometry
        Stage dimensions [m]; the message names the model-file key at fault.
    """
    for name in ("r", "t", "w", "l1", "l2", "chain_spacing", "transverse_joint_offset",
                 "vertical_joint_offset", "driving_block_width"):
        _positive(name, getattr(g, name))
    if not (math.isfinite(g.chain_offset) and g.chain_offset > 0):
        raise StagectlInputError(f"geometry.chain_offset = {g.chain_offset * 1e3:g} mm: the "
                                 "finite-element geometry needs a moving block of positive height")
    if g.t >= 2.0 * g.r:
        raise StagectlInputError(f"geometry.t = {g.t * 1e3:g} mm: a notch of minimum thickness t "
                                 f"must be thinner than its link (t < 2r = {2e3 * g.r:g} mm; the "
                                 f"link is 2r + t = {1e3 * g.link_width:g} mm wide)")
    bw = g.link_width
    if g.chain_spacing <= bw / 2 + CLEARANCE * 1e-3:
        raise StagectlInputError(
            f"geometry.chain_spacing = {g.chain_spacing * 1e3:g} mm: the two links of a four-bar "
            f"(each 2r + t = {bw * 1e3:g} mm wide) overlap; it must exceed "
            f"{(bw / 2 + CLEARANCE * 1e-3) * 1e3:g} mm")
    if g.chain_spacing - bw / 2 - 2 * CLEARANCE * 1e-3 <= 0:
        raise StagectlInputError(f"geometry.chain_spacing = {g.chain_spacing * 1e3:g} mm leaves no "
                                 "room for the platform stem between the links")


# --- building blocks (mm) ---------------------------------------------------------------------

def _chain(lay: Layout, x_axis: float, y_from: float, sign: int, r, t, l):
    """A hinge-link-hinge chain along y at x = x_axis from |y| = y_from outwards (local frame)."""
    bw = 2 * r + t
    y0, y1 = y_from, y_from + 4 * r + l
    disks, notches = [], []
    for yc in (y0 + r, y1 - r):
        for xs in (-1, 1):
            disks.append((x_axis + xs * (r + t / 2), sign * yc, r))
        notches.append(Notch((x_axis, sign * yc), (0.0, 1.0), r, t))
    lay.add_rect(x_axis - bw / 2, sign * y0, x_axis + bw / 2, sign * y1, disks)
    lay.notches += notches


def _double_four_bar(lay: Layout, r, t, l, a, d, *, block: str | None):
    """Moving block and four chains of a double four-bar in its local frame (working x)."""
    bw = 2 * r + t
    half = d + bw / 2
    lay.add_rect(-half, -a, half, a, region=block)
    for sx in (-1, 1):
        for sy in (-1, 1):
            _chain(lay, sx * d, a, sy, r, t, l)
    return half, a + 4 * r + l


def p_joint_layout(g: FlexureGeometry, *, which: str = "transverse") -> Layout:
    """A double four-bar P joint alone: clamped bars at the chains' outer ends (Fig 6.1).

    Parameters
    ----------
    g : FlexureGeometry
        Dimensions [m]; ``l1`` (``which="transverse"``) or ``l2`` is the link length.
    which : {"transverse", "vertical"}
        Which of the limb's P joints.

    Returns
    -------
    Layout
        Regions ``block`` (the moving block) and ``ground_top``/``ground_bottom`` (fixed);
        edge ``drive`` (the block's right face).
    """
    check_geometry(g)
    r, t, a, d = (1e3 * v for v in (g.r, g.t, g.chain_offset, g.chain_spacing))
    l = 1e3 * (g.l1 if which == "transverse" else g.l2)
    lay = Layout()
    half, outer = _double_four_bar(lay, r, t, l, a, d, block="block")
    for sy, name in ((1, "ground_top"), (-1, "ground_bottom")):
        lay.add_rect(-half, sy * outer, half, sy * (outer + FIXED_BAR_WIDTH), region=name)
        lay.fixed.append(name)
    lay.edges["drive"] = ((half, -a), (half, a))
    lay.info = dict(kind="p_joint", which=which)
    return lay


def double_parallelogram_layout(g: FlexureGeometry) -> Layout:
    """A double parallelogram P joint (Fig 2.2b, thesis Fig 6.4) with the same chains.

    The motion stage (centre, ``|y| <= a``) hangs on two chains at ``x = +-d/2`` from a
    secondary stage below them, which hangs on two chains at ``x = +-d`` from the
    clamped base beside the motion stage -- the reading of
    :func:`stagectl.stages.flexure_xy.mechanisms.double_parallelogram`.

    Parameters
    ----------
    g : FlexureGeometry
        Dimensions [m]; ``l1`` is the link length.

    Returns
    -------
    Layout
        Regions ``block`` (motion stage), ``secondary``, ``ground_left``/``ground_right``;
        edge ``drive`` (the motion stage's right face).
    """
    check_geometry(g)
    r, t, a, d = (1e3 * v for v in (g.r, g.t, g.chain_offset, g.chain_spacing))
    l = 1e3 * g.l1
    bw = 2 * r + t
    if d / 2 + bw / 2 + CLEARANCE / 2 > d - bw / 2:
        raise StagectlInputError(
            f"geometry.chain_spacing = {d:g} mm: the inner and outer links of a double "
            f"parallelogram overlap; it must exceed {2 * bw + CLEARANCE:.4g} mm")
    lay = Layout()
    half = d / 2 + bw / 2
    lay.add_rect(-half, -a, half, a, region="block")
    for sx in (-1, 1):
        _chain(lay, sx * d / 2, a, -1, r, t, l)
        _chain(lay, sx * d, a, -1, r, t, l)
    bottom = a + 4 * r + l
    lay.add_rect(-(d + bw / 2), -bottom - FIXED_BAR_WIDTH, d + bw / 2, -bottom, region="secondary")
    for sx, name in ((-1, "ground_left"), (1, "ground_right")):
        x0, x1 = sx * (d - bw / 2), sx * (d + bw / 2 + FIXED_BAR_WIDTH)
        lay.add_rect(x0, -a, x1, a + FIXED_BAR_WIDTH, region=name)
        lay.fixed.append(name)
    lay.edges["drive"] = ((half, -a), (half, a))
    lay.info = dict(kind="double_parallelogram")
    return lay


def _limb_a(g: FlexureGeometry, platform_wall: float) -> tuple[Layout, dict]:
    """Limb A's bodies (VJ with E, stem, TJ) and the platform's pocket round its TJ [mm]."""
    r, t, a, d = (1e3 * v for v in (g.r, g.t, g.chain_offset, g.chain_spacing))
    l1, l2 = 1e3 * g.l1, 1e3 * g.l2
    yT, yV = 1e3 * g.transverse_joint_offset, 1e3 * g.vertical_joint_offset
    wall = 1e3 * platform_wall
    bw = 2 * r + t
    c = CLEARANCE
    lay = Layout()

    # vertical P joint: local frame turned by 90 deg, centre (0, -yV); its moving block is E
    vj = Layout()
    half_v, outer_v = _double_four_bar(vj, r, t, l2, a, d, block="E")
    for sy, name in ((1, "ground_left"), (-1, "ground_right")):
        vj.add_rect(-half_v, sy * outer_v, half_v, sy * (outer_v + FIXED_BAR_WIDTH), region=name)
        vj.fixed.append(name)
    vj.edges["drive"] = ((-half_v, -a), (-half_v, a))        # lower face of E after turning
    lay.extend(_shifted(vj.transformed(90, ""), 0.0, -yV))

    # transverse P joint at (0, -yT): its moving block rides on E through a stem, its
    # outer chains end on the platform (the walls of a pocket cut into the platform)
    tj = Layout()
    half_t, outer_t = _double_four_bar(tj, r, t, l1, a, d, block="tj_block")
    lay.extend(_shifted(tj, 0.0, -yT))
    stem = min(a, d - bw / 2 - c)
    lay.add_rect(-stem, -yV, stem, -yT, region="stem")

    y_low = -yV + half_v + c                      # platform's outer edge, clear of the VJ chains
    pocket_lo, pocket_hi = -yT - outer_t, -yT + outer_t
    rim = pocket_lo - y_low
    if rim < MIN_FRAME_BAR:
        need = yT + outer_t + half_v + c + MIN_FRAME_BAR
        raise StagectlInputError(
            f"geometry.vertical_joint_offset = {yV:g} mm: the transverse and the vertical P joint "
            f"of a limb overlap (only {rim:.3g} mm left for the platform rim between them); it "
            f"must be at least {need:.4g} mm with transverse_joint_offset = {yT:g} mm")
    core = -pocket_hi
    if core < 2 * r:
        raise StagectlInputError(
            f"geometry.transverse_joint_offset = {yT:g} mm leaves no platform centre "
            f"({core:.3g} mm half size): it must exceed {outer_t + 2 * r:.4g} mm")
    if wall <= 0:
        raise StagectlInputError(f"platform wall {wall:g} mm must be > 0")
    info = dict(rim_mm=rim, platform_half_mm=-y_low, platform_arm_half_mm=half_t + c + wall,
                platform_core_half_mm=core, stem_width_mm=2 * stem, pocket_half_mm=half_t + c)
    pocket = ("rect", (-(half_t + c), pocket_lo, half_t + c, pocket_hi))
    slot = ("rect", (-(stem + c), y_low - 1.0, stem + c, pocket_lo + 1.0))
    return lay, dict(info, cuts=[pocket, slot])


def _shifted(lay: Layout, dx: float, dy: float) -> Layout:
    return lay.mapped(lambda p: (p[0] + dx, p[1] + dy))


def _map_shape(kind, data, f):
    if kind == "rect":
        a, b = f(data[:2]), f(data[2:])
        return "rect", (min(a[0], b[0]), min(a[1], b[1]), max(a[0], b[0]), max(a[1], b[1]))
    return "poly", [f(p) for p in data]


def _map_cut(cut, f):
    if isinstance(cut[0], str):
        return _map_shape(*cut, f)
    return (*f(cut[:2]), cut[2])


def _plus(half: float, arm: float):
    if arm >= half:
        return _rect_poly((-half, -half, half, half))
    return [(-arm, -half), (arm, -half), (arm, -arm), (half, -arm), (half, arm), (arm, arm),
            (arm, half), (-arm, half), (-arm, arm), (-half, arm), (-half, -arm), (-arm, -arm)]


def limb_layout(g: FlexureGeometry, *, platform_wall: float = 10e-3) -> Layout:
    """One limb (limb A) with the piece of platform round its transverse P joint.

    The vertical joint's frame bars are clamped; region ``platform`` is the piece.

    Parameters
    ----------
    g : FlexureGeometry
        Dimensions [m].
    platform_wall : float
        Width of the platform's walls beside the pocket [m].
    """
    check_geometry(g)
    lay, info = _limb_a(g, platform_wall)
    arm = info["platform_arm_half_mm"]
    top = -info["platform_core_half_mm"] + 10.0
    piece = (-arm, -info["platform_half_mm"], arm, top)
    lay.solids.append(("rect", piece, info.pop("cuts")))
    lay.regions["platform"] = _rect_poly(piece)
    lay.exclude["platform"] = [_rect_poly(c[1]) for c in lay.solids[-1][2]]
    lay.info = dict(info, kind="limb")
    return lay


def stage_layout(g: FlexureGeometry, *, platform_wall: float = 10e-3) -> Layout:
    """The whole 4-PP stage: limbs A..D (A turned by 0, 90, 180, 270 deg) and the platform.

    Parameters
    ----------
    g : FlexureGeometry
        Dimensions [m].
    platform_wall : float
        Width of the platform's walls beside each pocket [m]; the platform is a cross
        whose arms are ``2 (pocket half width + wall)`` wide (an assumed dimension: it
        sets the platform mass).

    Returns
    -------
    Layout
        Regions ``platform`` (the cross without its pockets), ``core`` (the square
        between the pockets, where platform loads act and platform motion is measured),
        ``E_A``..``E_D`` (driving blocks), ``stem_A``.., ``tj_block_A``..; edges
        ``drive_A`` (Y PZT, pushing along +y) and ``drive_B`` (X PZT, pushing along -x);
        the vertical joints' frame bars clamped.
    """
    check_geometry(g)
    limb, info = _limb_a(g, platform_wall)
    cuts = info.pop("cuts")
    lay = Layout()
    for k, name in enumerate("ABCD"):
        lay.extend(limb.transformed(90 * k, "_" + name))
    plus = _plus(info["platform_half_mm"], info["platform_arm_half_mm"])
    all_cuts = []
    for k in range(4):
        c, s_ = _cos_sin(90 * k)
        all_cuts += [_map_cut(ct, lambda p: (c * p[0] - s_ * p[1], s_ * p[0] + c * p[1]))
                     for ct in cuts]
    lay.solids.append(("poly", plus, all_cuts))
    lay.regions["platform"] = plus
    lay.exclude["platform"] = [_rect_poly(ct[1]) for ct in all_cuts]
    h = info["platform_core_half_mm"]
    lay.regions["core"] = _rect_poly((-h, -h, h, h))
    lay.info = dict(info, kind="stage", platform_wall_mm=1e3 * platform_wall)
    return lay


def cantilever_layout(length: float, height: float) -> Layout:
    """A rectangular cantilever ``length x height`` [m], clamped at ``x = 0`` (tests).

    Parameters
    ----------
    length, height : float
        Beam length and depth [m].
    """
    L, h = 1e3 * length, 1e3 * height
    lay = Layout()
    lay.add_rect(0.0, -h / 2, L, h / 2, region="beam")
    lay.add_rect(-2.0, -h / 2, 0.0, h / 2, region="clamp")
    lay.fixed.append("clamp")
    lay.edges["tip"] = ((L, -h / 2), (L, h / 2))
    lay.regions["tip_block"] = [(L - 1e-6, -h / 2), (L, -h / 2), (L, h / 2), (L - 1e-6, h / 2)]
    lay.info = dict(kind="cantilever")
    return lay


def notch_hinge_layout(g: FlexureGeometry, block: float = 4e-3) -> Layout:
    """One right-circular notch between a clamped block and a loaded block (tests).

    The notch axis is ``x``; its centre at the origin; the blocks are ``2r + t`` wide
    and ``block`` long.

    Parameters
    ----------
    g : FlexureGeometry
        ``r``, ``t`` [m] are used.
    block : float
        Length of the two end blocks [m].
    """
    check_geometry(g)
    r, t, b = 1e3 * g.r, 1e3 * g.t, 1e3 * block
    half = r + t / 2
    lay = Layout()
    disks = [(0.0, half, r), (0.0, -half, r)]
    lay.add_rect(-r, -half, r, half, disks)
    lay.add_rect(-r - b, -half, -r, half, region="clamp")
    lay.add_rect(r, -half, r + b, half, region="load")
    lay.fixed.append("clamp")
    lay.notches.append(Notch((0.0, 0.0), (1.0, 0.0), r, t))
    lay.info = dict(kind="notch")
    return lay


# --- meshing ----------------------------------------------------------------------------------

@dataclass
class FeaMesh:
    """A triangle mesh [m] with the layout it came from.

    Attributes
    ----------
    points : ndarray (2, N)
        Node coordinates [m].
    triangles : ndarray (3, M)
        Vertex indices.
    layout : Layout
        The part (in mm).
    mesh_size, notch_size : float
        Element sizes away from and at the notches [m].
    seconds : float
        Meshing time [s].
    """

    points: np.ndarray
    triangles: np.ndarray
    layout: Layout
    mesh_size: float
    notch_size: float
    seconds: float

    @property
    def n_elements(self) -> int:
        """Number of triangles."""
        return int(self.triangles.shape[1])


def _occ_shape(occ, kind, data):
    if kind == "rect":
        x0, y0, x1, y1 = data
        return occ.addRectangle(x0, y0, 0.0, x1 - x0, y1 - y0)
    pts = [occ.addPoint(x, y, 0.0) for x, y in data]
    lines = [occ.addLine(pts[i], pts[(i + 1) % len(pts)]) for i in range(len(pts))]
    return occ.addPlaneSurface([occ.addCurveLoop(lines)])


def mesh_layout(lay: Layout, mesh_size: float, notch_size: float | None = None, *,
                progress=None) -> FeaMesh:
    """Mesh a layout with gmsh (OpenCASCADE booleans, size field refined at the notches).

    Parameters
    ----------
    lay : Layout
        The part.
    mesh_size : float
        Element size away from the notches [m].
    notch_size : float, optional
        Element size on the notch arcs [m] (default ``mesh_size / 8``).
    progress : callable, optional
        Called with a message string at each stage.

    Returns
    -------
    FeaMesh
    """
    import gmsh

    if not (math.isfinite(mesh_size) and mesh_size > 0):
        raise StagectlInputError(f"--mesh-size must be a positive length, got {mesh_size!r} m")
    h = 1e3 * mesh_size
    hn = h / 8.0 if notch_size is None else 1e3 * notch_size
    t0 = time.perf_counter()
    say = progress or (lambda msg: None)
    gmsh.initialize(readConfigFiles=False, interruptible=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("flexure")
        occ = gmsh.model.occ
        say(f"geometry: {len(lay.solids)} solids, {len(lay.notches)} notches")
        tags = []
        for kind, data, disks in lay.solids:
            s = _occ_shape(occ, kind, data)
            if disks:
                tools = [(2, _occ_shape(occ, *dk)) if isinstance(dk[0], str)
                         else (2, occ.addDisk(dk[0], dk[1], 0.0, dk[2], dk[2])) for dk in disks]
                out, _ = occ.cut([(2, s)], tools)
                tags += out
            else:
                tags.append((2, s))
        if len(tags) > 1:
            tags, _ = occ.fuse(tags[:1], tags[1:])
        occ.synchronize()
        if not tags:
            raise StagectlInputError("the geometry is empty after the boolean operations")
        arcs = [tag for dim, tag in gmsh.model.getEntities(1) if gmsh.model.getType(1, tag) in ("Circle", "Ellipse")]
        f_dist = gmsh.model.mesh.field.add("Distance")
        gmsh.model.mesh.field.setNumbers(f_dist, "CurvesList", arcs)
        gmsh.model.mesh.field.setNumber(f_dist, "Sampling", 60)
        f_thr = gmsh.model.mesh.field.add("Threshold")
        gmsh.model.mesh.field.setNumber(f_thr, "InField", f_dist)
        gmsh.model.mesh.field.setNumber(f_thr, "SizeMin", hn)
        gmsh.model.mesh.field.setNumber(f_thr, "SizeMax", h)
        gmsh.model.mesh.field.setNumber(f_thr, "DistMin", 0.25 * hn)
        gmsh.model.mesh.field.setNumber(f_thr, "DistMax", 0.25 * hn + 2.0 * (h - hn))
        gmsh.model.mesh.field.setAsBackgroundMesh(f_thr)
        gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)
        gmsh.option.setNumber("Mesh.MeshSizeFromPoints", 0)
        gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 0)
        gmsh.option.setNumber("Mesh.Algorithm", 5)
        say(f"meshing (size {h:g} mm, notches {hn:.3g} mm)")
        gmsh.model.mesh.generate(2)
        node_tags, coords, _ = gmsh.model.mesh.getNodes()
        etypes, _, enodes = gmsh.model.mesh.getElements(2)
    finally:
        gmsh.finalize()
    tri = None
    for et, en in zip(etypes, enodes):
        if et == 2:
            tri = np.asarray(en, dtype=np.int64).reshape(-1, 3)
    if tri is None:
        raise StagectlInputError("gmsh produced no triangles")
    xyz = np.asarray(coords).reshape(-1, 3)
    index = np.full(int(np.max(node_tags)) + 1, -1, dtype=np.int64)
    index[np.asarray(node_tags, dtype=np.int64)] = np.arange(len(node_tags))
    used = np.unique(tri)
    remap = np.full(index.shape, -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    pts = xyz[index[used], :2].T * 1e-3
    tris = remap[tri].T
    # counter-clockwise orientation
    p = pts[:, tris]
    area = (p[0, 1] - p[0, 0]) * (p[1, 2] - p[1, 0]) - (p[0, 2] - p[0, 0]) * (p[1, 1] - p[1, 0])
    flip = area < 0
    tris[1:, flip] = tris[2:0:-1, flip]
    out = FeaMesh(points=pts, triangles=tris, layout=lay, mesh_size=mesh_size,
                  notch_size=hn * 1e-3, seconds=time.perf_counter() - t0)
    say(f"mesh: {out.n_elements} triangles, {pts.shape[1]} nodes ({out.seconds:.1f} s)")
    return out
