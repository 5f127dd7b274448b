"""The fused fast loop: the 400 Hz work (IMU, estimator prediction, attitude and rate control,
the mixers, the physics and the batteries' energy count) as compiled kernels over flat float64
arrays, called once for a run of steps. Mode logic, guidance, missions, failsafes, the slow
sensors' measurement updates and telemetry run in Python at the ticks between runs.

- ``estimation``: the IMU sample, the attitude filter, the position filters' prediction and
  the dead-reckoning bookkeeping, on the estimator's state array;
- ``control``: the PID law, the aerial inner loops and mixer, the aquatic loops, mixer and
  power limit, on the controllers' state arrays;
- ``loop``: the fused run of steps over all of them and the physics.
"""
