"""Nonlinear time-domain model (MODEL.md section 8): the exact convolution kernel, the
rational (state-space) fit of the guideway, the plant, the solvers and the
classification of the end state."""
