"""The VCM stage's experiments: plants (:mod:`.plants`), steps and trajectories
(:mod:`.paper`), ISO 230-2 (:mod:`.iso`)."""

__all__: list[str] = []
