"""Charts of hlstab results.  Imports :mod:`hlstab.results`, never the physics.

One module per chart family: :mod:`~hlstab.plot.gain_plane` (charts per speed, overlay),
:mod:`~hlstab.plot.speed` (eigenvalues versus speed), :mod:`~hlstab.plot.compare`
(guideway models compared, any two axes), :mod:`~hlstab.plot.simulation` (time
histories); :mod:`~hlstab.plot.choose` picks the chart for a result and writes chart
files; :mod:`~hlstab.plot.options` checks the options; :mod:`~hlstab.plot.style` and
:mod:`~hlstab.plot.draw` are the shared look and drawing pieces."""
