"""Tuning the VCM cascade: a CasADi rollout over plant scenarios (:mod:`.cascade`), its
verification on the full simulator (:mod:`.verify`), a derivative-free peer
(:mod:`.baseline`), voltage-limited step profiles (:mod:`.profiles`) and which of the
stage's parameters the scenarios perturb (:mod:`.scenarios`)."""

__all__: list[str] = []
