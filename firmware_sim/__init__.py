"""The simulated flight controller: physics, sensors, estimation, control, the autopilot and
the SITL that speaks MAVLink over UDP (docs/sitl.md)."""

import os

# The vehicle's matrices are a few rows wide: OpenBLAS's own worker threads gain nothing on
# them and spin between products, taking a third of a core each from whatever runs beside
# (another SITL, a campaign worker, the ground station). Read once, when a BLAS library
# loads (numpy's, or scipy's own later): so here, before either, unless the user chose.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
