"""Charts of hlstab results, drawn from the arrays and result objects they are handed (the
attributes the result protocol documents): the plot layer imports neither the result
classes nor the physics, reads no files and never uses pyplot (`matplotlib.figure.Figure`).

One module per chart family: `gain_plane` (charts per speed, overlay),
`speed` (eigenvalues versus speed), `compare`
(guideway models compared, any two axes), `simulation` (time
histories), `hopf` (criticality along the Hopf crossings); `choose` picks the chart
for a sweep (`hlstab.results.charts` reads the files and writes the chart files);
`options` checks the options; `derived` the quantities derived from stored results;
`style` and `draw` are the shared look and drawing pieces."""
