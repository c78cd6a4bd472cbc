"""Frequency-domain analysis of the loops stagectl builds.

- :mod:`stagectl.analysis.systems`: plants and blocks that python-control's tools
  accept by name (clean names after indexing and sampling, multi-rate helpers);
- :mod:`stagectl.analysis.loops`: the linearised loops of the configured controllers
  (VCM cascade: current, velocity, position; a discrete PID on any plant; the PZT
  stage's PID);
- :mod:`stagectl.analysis.margins`: crossover, gain / phase / disk margins, peak
  sensitivities, a discrete-safe closed-loop bandwidth, resonances;
- :mod:`stagectl.analysis.frf`: multisine excitation, H1 estimate with coherence and
  a simulated frequency-response measurement on the nonlinear sampled-data model.

Import from the modules, e.g. ``from stagectl.analysis.margins import loop_margins``.
"""
