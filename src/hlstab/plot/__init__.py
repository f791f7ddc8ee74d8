"""Charts of hlstab results.  Imports `hlstab.results`, never the physics.

One module per chart family: `gain_plane` (charts per speed, overlay),
`speed` (eigenvalues versus speed), `compare`
(guideway models compared, any two axes), `simulation` (time
histories); `choose` picks the chart for a result and writes chart
files; `options` checks the options; `style` and
`draw` are the shared look and drawing pieces."""
