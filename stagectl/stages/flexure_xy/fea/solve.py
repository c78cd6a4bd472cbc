"""Plane-stress linear elasticity of a meshed flexure part with scikit-fem.

Quadratic triangles (``ElementTriP2``), plane stress with the plate thickness ``w``
(``lambda* = E nu / (1 - nu^2)``, ``mu = E / (2 (1 + nu))``), clamped regions removed
from the system (condensation), static load cases solved with one sparse LU
factorisation, the first modes from ``K phi = w^2 M phi`` with shift-invert
(``scipy.sparse.linalg.eigsh``, shift 0), and von Mises stress at the element
vertices.  Loads and measurements are *work-conjugate averages*: a force ``F``
spread uniformly over a region (or an edge) has the load vector ``F g``, and
``g^T u`` is the region's mean displacement; a moment uses the least-squares
rotation about the region's centroid.

References
----------
.. [1] T. Gustafsson, G. D. McBain, "scikit-fem: A Python package for finite element
   assembly", Journal of Open Source Software 5(52), 2369, 2020.
.. [2] C. Geuzaine, J.-F. Remacle, "Gmsh: a three-dimensional finite element mesh
   generator with built-in pre- and post-processing facilities", Int. J. Numer.
   Meth. Eng. 79(11), 1309-1331, 2009.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ....errors import StagectlInputError
from .geometry import FeaMesh

__all__ = ["PlaneStressModel", "build_model", "von_mises"]


def _inside(poly_mm, pts_m, tol_mm=1e-6):
    from matplotlib.path import Path

    return Path(np.asarray(poly_mm)).contains_points((pts_m * 1e3).T, radius=tol_mm) | \
        Path(np.asarray(poly_mm)).contains_points((pts_m * 1e3).T, radius=-tol_mm)


@dataclass
class PlaneStressModel:
    """Assembled plane-stress model of one mesh.

    Attributes
    ----------
    mesh : FeaMesh
    E, nu, rho, w : float
        Young's modulus [Pa], Poisson's ratio, density [kg/m^3], plate thickness [m].
    K, M : scipy.sparse matrix
        Stiffness [N/m] and mass [kg] matrices of all degrees of freedom.
    free : ndarray
        Degrees of freedom not clamped.
    """

    mesh: FeaMesh
    E: float
    nu: float
    rho: float
    w: float
    K: sp.csr_matrix
    M: sp.csr_matrix
    free: np.ndarray
    basis: object
    skmesh: object
    element_density: np.ndarray
    seconds_assembly: float
    _lu: object = None

    @property
    def n_dofs(self) -> int:
        """Number of unknowns after the clamped ones are removed."""
        return int(self.free.size)

    # --- regions ----------------------------------------------------------------------------
    def elements_in(self, name: str) -> np.ndarray:
        """Indices of the triangles whose centroid lies in a region.

        Parameters
        ----------
        name : str
            Region of the layout (its ``exclude`` polygons are taken out).
        """
        poly = self.mesh.layout.regions.get(name)
        if poly is None:
            raise KeyError(name)
        c = self.skmesh.p[:, self.skmesh.t].mean(axis=1)
        mask = _inside(poly, c)
        for hole in self.mesh.layout.exclude.get(name, ()):
            mask &= ~_inside(hole, c)
        return np.nonzero(mask)[0]

    def region_operator(self, name: str) -> np.ndarray:
        """``(ndof, 3)``: columns give the mean ``ux``, mean ``uy`` and the rotation of a region.

        Used as a load (a unit force spread over the area, a unit moment as a linear
        shear field) and as the work-conjugate measurement.

        Parameters
        ----------
        name : str
            Region of the layout.
        """
        from skfem import Basis, LinearForm, asm

        idx = self.elements_in(name)
        if idx.size == 0:
            raise StagectlInputError(f"region {name!r} holds no elements (mesh too coarse?)")
        b = Basis(self.skmesh, self.basis.elem, elements=idx, intorder=4)
        area = float(b.dx.sum())
        X = b.mapping.F(b.X, tind=b.tind)        # quadrature points (2, nel, nqp) [m]
        xc = float((X[0] * b.dx).sum() / area)
        yc = float((X[1] * b.dx).sum() / area)
        ip = float((((X[0] - xc) ** 2 + (X[1] - yc) ** 2) * b.dx).sum())

        @LinearForm
        def gx(v, w):
            return v[0] / area

        @LinearForm
        def gy(v, w):
            return v[1] / area

        @LinearForm
        def gt(v, w):
            return (-(w.x[1] - yc) * v[0] + (w.x[0] - xc) * v[1]) / ip

        return np.column_stack([asm(gx, b), asm(gy, b), asm(gt, b)])

    def edge_operator(self, name: str) -> np.ndarray:
        """``(ndof, 2)``: mean ``ux``, ``uy`` over a boundary segment (a traction load).

        Parameters
        ----------
        name : str
            Edge of the layout.
        """
        from skfem import FacetBasis, LinearForm, asm

        (x0, y0), (x1, y1) = (np.asarray(p) * 1e-3 for p in self.mesh.layout.edges[name])
        m = self.skmesh
        bf = m.boundary_facets()
        mid = m.p[:, m.facets[:, bf]].mean(axis=1)
        d = np.array([x1 - x0, y1 - y0])
        length = float(np.hypot(*d))
        rel = mid - np.array([[x0], [y0]])
        along = (rel[0] * d[0] + rel[1] * d[1]) / length
        off = np.abs(rel[0] * d[1] - rel[1] * d[0]) / length
        sel = bf[(off < 1e-9) & (along > 0) & (along < length)]
        if sel.size == 0:
            raise StagectlInputError(f"edge {name!r} has no boundary facets")
        fb = FacetBasis(m, self.basis.elem, facets=sel, intorder=4)
        L = float(fb.dx.sum())

        @LinearForm
        def gx(v, w):
            return v[0] / L

        @LinearForm
        def gy(v, w):
            return v[1] / L

        return np.column_stack([asm(gx, fb), asm(gy, fb)])

    def mass_of(self, name: str) -> float:
        """Mass of a region [kg] (its triangles' area times density and thickness).

        Parameters
        ----------
        name : str
            Region of the layout.
        """
        idx = self.elements_in(name)
        return float((self._areas()[idx] * self.element_density[idx]).sum() * self.w)

    def total_mass(self) -> float:
        """Mass of the whole part [kg]."""
        return float((self._areas() * self.element_density).sum() * self.w)

    def _areas(self):
        p = self.skmesh.p[:, self.skmesh.t]
        return 0.5 * np.abs((p[0, 1] - p[0, 0]) * (p[1, 2] - p[1, 0])
                            - (p[0, 2] - p[0, 0]) * (p[1, 1] - p[1, 0]))

    # --- solves ------------------------------------------------------------------------------
    def _factor(self):
        if self._lu is None:
            Kff = self.K[self.free][:, self.free].tocsc()
            self._lu = spla.splu(Kff, permc_spec="COLAMD")
        return self._lu

    def solve(self, B: np.ndarray) -> np.ndarray:
        """Displacements [m] for load vectors.

        Parameters
        ----------
        B : ndarray (ndof,) or (ndof, k)
            Load vectors [N]; entries on clamped degrees of freedom are ignored.
        """
        B = np.asarray(B, dtype=float)
        one = B.ndim == 1
        B2 = B[:, None] if one else B
        U = np.zeros_like(B2)
        U[self.free] = self._factor().solve(np.ascontiguousarray(B2[self.free]))
        return U[:, 0] if one else U

    def modes(self, k: int = 4, springs=()):
        """The first ``k`` natural frequencies [Hz] and mode shapes.

        Parameters
        ----------
        k : int
            Number of modes.
        springs : sequence of (g, stiffness)
            Grounded springs on the work-conjugate displacement ``g^T u`` (e.g. a PZT
            stack on a driving face), ``stiffness`` [N/m].

        Returns
        -------
        freqs : ndarray (k,)
        shapes : ndarray (ndof, k)
            Mass-normalised mode shapes.
        """
        f = self.free
        Kff = self.K[f][:, f].tocsc()
        Mff = self.M[f][:, f].tocsc()
        lu = self._factor()
        if springs:
            G = np.column_stack([g[f] for g, _ in springs])
            kp = np.array([s for _, s in springs], dtype=float)
            KinvG = lu.solve(np.ascontiguousarray(G))
            S = np.diag(1.0 / kp) + G.T @ KinvG
            Sinv = np.linalg.inv(S)

            def opinv(x):
                y = lu.solve(np.asarray(x, dtype=float).ravel())
                return y - KinvG @ (Sinv @ (G.T @ y))

            def amul(x):
                x = np.asarray(x, dtype=float).ravel()
                return Kff @ x + G @ (kp * (G.T @ x))
        else:
            def opinv(x):
                return lu.solve(np.asarray(x, dtype=float).ravel())

            def amul(x):
                return Kff @ np.asarray(x, dtype=float).ravel()

        n = Kff.shape[0]
        OP = spla.LinearOperator((n, n), matvec=opinv, dtype=float)
        A = spla.LinearOperator((n, n), matvec=amul, dtype=float)
        v0 = np.ones(n)      # deterministic start vector
        lam, vec = spla.eigsh(A, k=k, M=Mff, sigma=0.0, which="LM", OPinv=OP, v0=v0,
                              ncv=max(2 * k + 1, 20), tol=1e-10)
        order = np.argsort(lam)
        lam, vec = lam[order], vec[:, order]
        shapes = np.zeros((self.K.shape[0], k))
        shapes[f] = vec
        return np.sqrt(np.maximum(lam, 0.0)) / (2 * math.pi), shapes

    def von_mises(self, u: np.ndarray) -> np.ndarray:
        """Von Mises stress [Pa] at the three vertices of every triangle, shape (nel, 3).

        Parameters
        ----------
        u : ndarray (ndof,)
            Displacements [m].
        """
        from skfem import Basis

        X = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
        bv = Basis(self.skmesh, self.basis.elem, quadrature=(X, np.full(3, 1.0 / 6.0)))
        G = bv.interpolate(u).grad           # (2, 2, nel, 3)
        return von_mises(G, self.E, self.nu)

    def hinge_elements(self) -> np.ndarray:
        """Boolean mask of the triangles inside a notch block."""
        c = self.skmesh.p[:, self.skmesh.t].mean(axis=1) * 1e3
        mask = np.zeros(c.shape[1], dtype=bool)
        for n in self.mesh.layout.notches:
            mask |= n.contains(c)
        return mask


def von_mises(grad, E: float, nu: float) -> np.ndarray:
    """Plane-stress von Mises stress from displacement gradients ``grad[i, j] = du_i/dx_j``.

    Parameters
    ----------
    grad : ndarray (2, 2, ...)
        Displacement gradient.
    E, nu : float
        Young's modulus [Pa] and Poisson's ratio.

    Examples
    --------
    Uniaxial strain ``e`` free in y gives ``sigma_x = E e`` (and von Mises ``E e``):

    >>> import numpy as np
    >>> g = np.zeros((2, 2, 1)); g[0, 0] = 1e-3; g[1, 1] = -0.3e-3
    >>> float(von_mises(g, 70e9, 0.3)[0]) / 1e6
    70.0
    """
    exx, eyy = grad[0, 0], grad[1, 1]
    gxy = grad[0, 1] + grad[1, 0]
    c = E / (1.0 - nu ** 2)
    sx = c * (exx + nu * eyy)
    sy = c * (eyy + nu * exx)
    txy = E / (2.0 * (1.0 + nu)) * gxy
    return np.sqrt(sx ** 2 - sx * sy + sy ** 2 + 3.0 * txy ** 2)


def build_model(mesh: FeaMesh, *, E: float, nu: float, rho: float, w: float,
                densities: dict | None = None, progress=None) -> PlaneStressModel:
    """Assemble stiffness and mass of a mesh (P2 plane stress, thickness ``w``).

    Parameters
    ----------
    mesh : FeaMesh
        The triangle mesh and its layout.
    E, nu, rho, w : float
        Young's modulus [Pa], Poisson's ratio [1], density [kg/m^3], thickness [m].
    densities : dict, optional
        Region name -> density [kg/m^3] replacing ``rho`` there (e.g. a platform that
        carries a payload).
    progress : callable, optional
        Called with a message string.

    Returns
    -------
    PlaneStressModel
    """
    from skfem import Basis, BilinearForm, ElementTriP2, ElementVector, MeshTri, asm
    from skfem.helpers import dot
    from skfem.models.elasticity import linear_elasticity

    t0 = time.perf_counter()
    say = progress or (lambda msg: None)
    m = MeshTri(np.ascontiguousarray(mesh.points), np.ascontiguousarray(mesh.triangles))
    e = ElementVector(ElementTriP2())
    basis = Basis(m, e, intorder=4)
    lam = E * nu / (1.0 - nu ** 2)             # plane-stress Lame parameters
    mu = E / (2.0 * (1.0 + nu))
    # gradients of P2 on straight triangles are linear: order 2 integrates K exactly
    K = w * asm(linear_elasticity(lam, mu), Basis(m, e, intorder=2))
    rho_el = np.full(m.t.shape[1], float(rho))
    model = PlaneStressModel(mesh=mesh, E=E, nu=nu, rho=rho, w=w, K=None, M=None, free=None,
                             basis=basis, skmesh=m, element_density=rho_el,
                             seconds_assembly=0.0)
    for name, value in (densities or {}).items():
        rho_el[model.elements_in(name)] = value

    @BilinearForm
    def mass(u, v, w_):
        return w_.rho * dot(u, v)

    nq = basis.X.shape[1]
    M = w * asm(mass, basis, rho=np.repeat(rho_el[:, None], nq, axis=1))
    fixed = np.zeros(basis.N, dtype=bool)
    for name in mesh.layout.fixed:
        fixed |= _inside(mesh.layout.regions[name], basis.doflocs)
    model.K, model.M = K.tocsr(), M.tocsr()
    model.free = np.nonzero(~fixed)[0]
    model.seconds_assembly = time.perf_counter() - t0
    say(f"assembled {basis.N} dofs ({model.n_dofs} free) in {model.seconds_assembly:.1f} s")
    return model
