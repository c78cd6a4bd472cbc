"""The PZT stage's experiments: identification (:mod:`.hysteresis`) and control
(:mod:`.control`)."""

__all__: list[str] = []
