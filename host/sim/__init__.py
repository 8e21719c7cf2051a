"""Closed-loop simulation of the thesis experiments (chapter 6): plant, sensors, disturbances,
the runner that drives the C core (or the float64 reference), the metrics, and the run as an IMU
log with truth (log.py, `simulate --log`). fast.py runs the plant and sensors in C next to the
core (host/simc/), the default for the core; plant.py and sensors.py are its NumPy reference."""
