"""Finite-element check of the flexure stage: gmsh geometry, scikit-fem plane stress.

Needs the optional dependencies ``gmsh`` and ``scikit-fem`` (``pip install
'stagectl[fea]'``); they are imported only when a mesh is built or a model assembled.

* :mod:`.geometry` -- planar layouts (P joint, limb, stage, test parts) and gmsh meshing;
* :mod:`.solve` -- plane-stress assembly, static solves, modes, von Mises stress;
* :mod:`.compare` -- the stage's load cases beside the compliance-matrix model.
"""
