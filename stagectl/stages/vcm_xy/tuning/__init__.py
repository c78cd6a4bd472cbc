"""Tuning the VCM cascade: a CasADi rollout over plant scenarios (:mod:`.cascade`), its
verification on the full simulator (:mod:`.verify`), a derivative-free peer
(:mod:`.baseline`) and voltage-limited step profiles (:mod:`.profiles`)."""

__all__: list[str] = []
