"""Nonlinear time-domain model (docs/model.md sections 2, 8, 9).

* `.kernel` - the exact convolution kernel weights of the guideway;
* `.rational` - the stable rational (state-space) fit of the receptance;
* `.plant` - vehicle, magnet and controller (``Plant``), initial offsets,
  the solvers' output (``Trajectory``);
* `.solvers` - the solvers behind one interface and a registry
  (``solve(..., method="fast" | "reference")``);
* `.classify` - the verdict on a history (decays, limit cycle, grows, collision).

No config objects here: `hlstab.runs.simulation` is the bridge from a
config; `hlstab.results.simulation` holds the result and its files.
"""
