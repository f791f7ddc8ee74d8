"""Nonlinear time-domain model (MODEL.md sections 2, 8, 9).

* :mod:`.kernel` - the exact convolution kernel weights of the guideway;
* :mod:`.rational` - the stable rational (state-space) fit of the receptance;
* :mod:`.plant` - vehicle, magnet and controller (``Plant``), initial offsets,
  the solvers' output (``Trajectory``);
* :mod:`.solvers` - the solvers behind one interface and a registry
  (``solve(..., method="fast" | "reference")``);
* :mod:`.classify` - the verdict on a history (decays, limit cycle, grows, collision).

No config objects here: :mod:`hlstab.runs.simulation` is the bridge from a
config; :mod:`hlstab.results.simulation` holds the result and its files.
"""
