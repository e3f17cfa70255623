"""Fitting echinus's model to a robot from its recorded runs (``echinus calibrate``; docs/calibration.md):
``logs`` (run folders and MCAP files as a calibration reads them, the windows), ``problem`` (the
parameters and the multiple-shooting residual), ``fit`` (the solver and the intervals), ``report`` (the
command's job: model.toml, fit.json, report.md, the figure). The fitted ``[model]`` table is a plant:
``echinus.sim.model_table``."""
