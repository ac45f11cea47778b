"""The graph's sample period, which the simulator, the controller and the tuner share."""

SAMPLE_PERIOD_S = 2e-4
"""5 kHz (paper Table 1). The controller's velocity estimate and integrator, the tuner's
designs and the markers' sim-time stamps all assume it, so the simulator refuses another
`sample_period_s`; the in-process core (studies, tests) takes any period."""
