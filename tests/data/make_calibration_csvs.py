"""Regenerate the calibration CSVs of tests/data (deterministic; run from the repo root:
.venv/bin/python tests/data/make_calibration_csvs.py). The truth of each file is in
calibration_truth.json; tests/test_calibration.py reads both."""
import json
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

HERE = Path(__file__).resolve().parent
rng = np.random.default_rng(20240601)

# Magnetometer (4.26): B_m = W R b + V, b = B [cos d, 0, sin d], random orientations R.
B_UT, DELTA = 48.0, -1.0
W = np.array([[1.08, 0.06, -0.03], [0.06, 0.93, 0.04], [-0.03, 0.04, 1.0]])
W = W / np.cbrt(np.linalg.det(W))           # det W = 1: the fit's scale convention
V = np.array([22.5, -31.0, 14.0])
b = B_UT * np.array([np.cos(DELTA), 0.0, np.sin(DELTA)])
R = Rotation.random(400, random_state=7).as_matrix()
mag = (R @ b) @ W.T + V + rng.normal(scale=0.25, size=(400, 3))
t = np.arange(400) * 0.02
with open(HERE / "mag_tumble.csv", "w") as fh:
    fh.write("t_s,mx,my,mz,temp_c\n")          # extra columns are allowed
    for ti, m in zip(t, mag):
        fh.write(f"{ti:.2f},{m[0]:.4f},{m[1]:.4f},{m[2]:.4f},24.5\n")

# A spin in place: yaw only, so the points lie on a circle (a plane).
yaw = np.linspace(0.0, 4.0 * np.pi, 200)
Rz = Rotation.from_euler("z", yaw[:, None]).as_matrix()
spin = (Rz.transpose(0, 2, 1) @ b) @ W.T + V + rng.normal(scale=0.25, size=(200, 3))
with open(HERE / "mag_spin.csv", "w") as fh:
    fh.write("mx,my,mz\n")
    for m in spin:
        fh.write(f"{m[0]:.4f},{m[1]:.4f},{m[2]:.4f}\n")

# Still recordings: accelerometer level (gravity on +z) with an offset, gyroscope with a bias.
G = 9.8
acc_bias = np.array([0.12, -0.07, 0.21])
acc = np.array([0.0, 0.0, G]) + acc_bias + rng.normal(scale=0.02, size=(250, 3))
with open(HERE / "accel_still.csv", "w") as fh:
    fh.write("# still, level, 50 Hz\n")         # comment lines before the header are skipped
    fh.write("t_s, AX, AY, AZ\n")                # names are matched case-insensitively
    for ti, a in zip(t, acc):
        fh.write(f"{ti:.2f},{a[0]:.5f},{a[1]:.5f},{a[2]:.5f}\n")
gyro_bias = np.array([0.011, -0.004, 0.0072])
gyro = gyro_bias + rng.normal(scale=0.002, size=(250, 3))
with open(HERE / "gyro_still.csv", "w") as fh:
    fh.write("gx,gy,gz\n")
    for g in gyro:
        fh.write(f"{g[0]:.6f},{g[1]:.6f},{g[2]:.6f}\n")

# Broken files.
(HERE / "mag_text.csv").write_text("mx,my,mz\n1.0,2.0,3.0\n1.5,abc,3.0\n")
(HERE / "mag_missing_column.csv").write_text("mx,my,temp\n1.0,2.0,3.0\n")
(HERE / "mag_nan.csv").write_text("mx,my,mz\n" + "1.0,2.0,3.0\n" * 12 + "nan,2.0,3.0\n")

json.dump({"mag_tumble.csv": {"hard_iron": V.tolist(), "soft_iron": W.tolist(),
                              "field_strength": B_UT, "noise_std": 0.25},
           "mag_spin.csv": {"hard_iron": V.tolist()},
           "accel_still.csv": {"bias_m_s2": acc_bias.tolist(), "gravity_m_s2": G,
                               "accel_offset_m_s2": (-acc_bias).tolist()},
           "gyro_still.csv": {"gyro_offset_rad_s": (-gyro_bias).tolist()}},
          open(HERE / "calibration_truth.json", "w"), indent=2)
