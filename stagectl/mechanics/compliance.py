"""The planar compliance-matrix method (Huang 2011, section 3.1; eqs 3-5..3-16, 3-22, 3-23).

A compliance ``C`` (3x3, order ``[x, y, theta_z]``) relates a wrench ``[Fx, Fy, Mz]``
applied at a frame's origin to the displacement ``[dx, dy, theta]`` of that point.
Moving it to another frame is ``C_j = T C_i T^T`` (eq 3-22), serial elements add
their compliances (eq 3-8), parallel elements add their stiffnesses (eq 3-14).

Every function works with numpy arrays and with CasADi matrices (see
:mod:`._backend`).

Examples
--------
A compliance moved to a frame and back is unchanged:

>>> import numpy as np
>>> C = np.diag([1e-9, 3e-7, 0.07])
>>> back = transform(transform(C, (0.01, 0.02), 0.3), (0.01, 0.02), 0.3, inverse=True)
>>> bool(np.allclose(back, C, rtol=1e-9, atol=1e-12 * abs(C).max()))
True
"""

from __future__ import annotations

from ._backend import namespace

__all__ = ["transformation", "transform", "rotate", "serial", "parallel", "stiffness"]


def transformation(position, angle=0.0):
    """Transformation matrix ``T`` of thesis eq 3-23.

    Parameters
    ----------
    position : (px, py)
        Origin of frame i expressed in frame j [m].
    angle : float
        Rotation of frame i's axes with respect to frame j's [rad].

    Returns
    -------
    T : 3x3
        ``[[1, 0, py], [0, 1, -px], [0, 0, 1]] @ [[c, -s, 0], [s, c, 0], [0, 0, 1]]``,
        so that a displacement at frame i's origin, in frame i, maps to the
        displacement at frame j's origin, in frame j: ``D_j = T D_i``.
    """
    px, py = position
    ns = namespace(px, py, angle)
    c, s = ns.cos(angle), ns.sin(angle)
    return ns.matrix([[c, -s, py],
                      [s, c, -px],
                      [0.0, 0.0, 1.0]])


def transform(C, position, angle=0.0, *, inverse: bool = False):
    """Move compliance ``C`` from frame i to frame j: ``C_j = T C_i T^T`` (eq 3-22).

    With ``inverse=True``, ``C`` is given in frame j and the result is in frame i
    (``C_i = T^-1 C_j T^-T``).

    Parameters
    ----------
    C : ndarray, shape (3, 3)
        Compliance [m/N, 1/N, rad/(N m)] (numbers or CasADi symbols).
    position : (float, float)
        Origin of frame i in frame j [m].
    angle : float
        Rotation of frame i relative to frame j [rad].
    inverse : bool
        ``C`` is given in frame j; return it in frame i.
    """
    T = transformation(position, angle)
    if inverse:
        T = namespace(T).inv(T)
    return T @ C @ T.T


def rotate(C, angle):
    """``C`` rotated by ``angle`` about the frame origin (thesis eqs 3-25, 3-33..3-35).

    Parameters
    ----------
    C : ndarray, shape (3, 3)
        Compliance [m/N, 1/N, rad/(N m)].
    angle : float
        Rotation [rad].
    """
    return transform(C, (0.0, 0.0), angle)


def serial(*compliances):
    """Serial connection: compliances (in one common frame) add (eq 3-8).

    Parameters
    ----------
    *compliances : ndarray, shape (3, 3)
        Compliances in one common frame [m/N, 1/N, rad/(N m)].
    """
    if not compliances:
        raise ValueError("serial() needs at least one compliance")
    total = compliances[0]
    for C in compliances[1:]:
        total = total + C
    return total


def stiffness(C):
    """The stiffness ``K = C^-1``.

    Parameters
    ----------
    C : ndarray, shape (3, 3)
        Compliance [m/N, 1/N, rad/(N m)].
    """
    return namespace(C).inv(C)


def parallel(*compliances):
    """Parallel connection: stiffnesses (in one common frame) add (eq 3-14).

    Parameters
    ----------
    *compliances : ndarray, shape (3, 3)
        Compliances in one common frame [m/N, 1/N, rad/(N m)].

    Examples
    --------
    >>> import numpy as np
    >>> C = np.diag([1.0, 2.0, 4.0])
    >>> np.diag(parallel(C, C)).tolist()
    [0.5, 1.0, 2.0]
    """
    if not compliances:
        raise ValueError("parallel() needs at least one compliance")
    ns = namespace(*compliances)
    K = ns.inv(compliances[0])
    for C in compliances[1:]:
        K = K + ns.inv(C)
    return ns.inv(K)
