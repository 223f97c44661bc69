#!/usr/bin/env python3
"""The paper's calibration (Zou et al., eqs. 5-19, rows corrected per docs/method.md), vectorised in
numpy: the comparison for `peghole calibrate --model paper --no-robust`
(`cargo bench --bench cli_calibrate` runs both on the same file).

One `loadtxt`, the rotation vectors turned into matrices in one batched Rodrigues formula,
one `lstsq` per stage: the torque step (p, k), the linear force step
u = (G cos t, G sin t, G, F0) and the re-solve of (G, F0) with t fixed; M0 = k + p x F0.

    python benches/numpy_calib.py SAMPLES.csv [--check REPORT.json]

prints the calibration and the seconds from before `loadtxt` to after the last `lstsq`
(the process's own start and `import numpy` are outside that figure; the bench times the
whole process). With --check it compares with `peghole calibrate --model paper --no-robust
--json` and exits 1 on a difference above 1e-9 relative.
"""

import json
import sys
import time

import numpy as np

COLUMNS = ["tcp_rx", "tcp_ry", "tcp_rz", "fx", "fy", "fz", "tx", "ty", "tz"]


def base_from_flange(rotation_vectors):
    """Rodrigues' formula for n rotation vectors at once: (n, 3) -> (n, 3, 3)."""
    angle = np.linalg.norm(rotation_vectors, axis=1)
    safe = np.where(angle > 0.0, angle, 1.0)
    k = rotation_vectors / safe[:, None]
    kx, ky, kz = k[:, 0], k[:, 1], k[:, 2]
    zero = np.zeros_like(kx)
    cross = np.stack(
        [
            np.stack([zero, -kz, ky], axis=1),
            np.stack([kz, zero, -kx], axis=1),
            np.stack([-ky, kx, zero], axis=1),
        ],
        axis=1,
    )
    s = np.sin(angle)[:, None, None]
    c = (1.0 - np.cos(angle))[:, None, None]
    return np.eye(3)[None, :, :] + s * cross + c * (cross @ cross)


def calibrate(path):
    with open(path) as f:
        header = [h.strip() for h in f.readline().split(",")]
    cols = [header.index(c) for c in COLUMNS]
    data = np.loadtxt(path, delimiter=",", skiprows=1, usecols=cols, ndmin=2)
    n = data.shape[0]
    force, torque = data[:, 3:6], data[:, 6:9]
    # The base z axis seen from the wrist: R_WB e_z = third row of R_BW.
    r = base_from_flange(data[:, 0:3])[:, 2, :]
    ones, zeros = np.ones(n), np.zeros(n)

    # eq. (5): M = p x F + k, rows interleaved per sample (x, y, z).
    fx, fy, fz = force[:, 0], force[:, 1], force[:, 2]
    a = np.empty((n, 3, 6))
    a[:, 0] = np.stack([zeros, fz, -fy, ones, zeros, zeros], axis=1)
    a[:, 1] = np.stack([-fz, zeros, fx, zeros, ones, zeros], axis=1)
    a[:, 2] = np.stack([fy, -fx, zeros, zeros, zeros, ones], axis=1)
    pk = np.linalg.lstsq(a.reshape(3 * n, 6), torque.reshape(3 * n), rcond=None)[0]
    p, k = pk[:3], pk[3:]

    # eq. (15), corrected rows: u = [G cos t, G sin t, G, Fx0, Fy0, Fz0].
    a[:, 0] = np.stack([-r[:, 0], -r[:, 1], zeros, ones, zeros, zeros], axis=1)
    a[:, 1] = np.stack([-r[:, 1], r[:, 0], zeros, zeros, ones, zeros], axis=1)
    a[:, 2] = np.stack([zeros, zeros, -r[:, 2], zeros, zeros, ones], axis=1)
    u = np.linalg.lstsq(a.reshape(3 * n, 6), force.reshape(3 * n), rcond=None)[0]
    theta = np.arctan2(u[1], u[0])

    # G and F0 re-solved with t fixed: F = G dir + F0, dir = -Rz(t)^T r (eq. 9).
    c, s = np.cos(theta), np.sin(theta)
    sensor_from_wrist = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    direction = -(r @ sensor_from_wrist.T)
    b = np.zeros((n, 3, 4))
    b[:, :, 0] = direction
    b[:, :, 1:] = np.eye(3)[None, :, :]
    g_f0 = np.linalg.lstsq(b.reshape(3 * n, 4), force.reshape(3 * n), rcond=None)[0]
    gravity_n, bias_force = g_f0[0], g_f0[1:]
    bias_torque = k + np.cross(p, bias_force)  # eq. (19), corrected per docs/method.md
    return {
        "samples": n,
        "gravity_n": float(gravity_n),
        "mounting_angle_rad": float(theta),
        "centroid_m": p.tolist(),
        "bias_force": bias_force.tolist(),
        "bias_torque": bias_torque.tolist(),
    }


def main(argv):
    if len(argv) not in (2, 4) or (len(argv) == 4 and argv[2] != "--check"):
        sys.stderr.write(__doc__)
        return 2
    t0 = time.perf_counter()
    result = calibrate(argv[1])
    result["seconds"] = time.perf_counter() - t0
    print(json.dumps(result))
    if len(argv) == 4:
        with open(argv[3]) as f:
            report = json.load(f)
        for key in ["gravity_n", "mounting_angle_rad", "centroid_m", "bias_force", "bias_torque"]:
            ours = np.atleast_1d(result[key])
            theirs = np.atleast_1d(report[key])
            scale = max(np.max(np.abs(theirs)), 1e-3)
            if np.max(np.abs(ours - theirs)) > 1e-9 * scale:
                sys.stderr.write(f"error: {key}: numpy {ours} vs peghole {theirs}\n")
                return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
