"""codegen: the design pipeline of the robot (LQR, Klancar, Kalman gains, calibration fits) and the
renderer of the C headers in firmware/generated/ from the one config file codegen/robot.toml.

``python -m codegen --help`` lists the commands. The design functions are pure and importable:
``codegen.lqr``, ``codegen.kalman``, ``codegen.klancar``, ``codegen.calibration``; the config
loader is ``codegen.config.load_config``.
"""

__version__ = "0.1.0"
