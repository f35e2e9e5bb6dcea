#!/usr/bin/python3
"""How far an odometry's motion through given windows of scans is off the reference's, against
what two constant-velocity extrapolations would have made of the same windows.

For a window of scans a..b and each pair of TUM trajectories (an estimate and its reference, e.g.
`vmpp_lo --out E.tum --reference-out R.tum`, one pair per seed), it prints the norm of the error of
the relative translation from scan a to scan b, expressed in the frame of scan a, for
  - the estimate;
  - body-frame constant motion: each step repeats the previous step's translation in the previous
    body frame (what LidarOdometry::lastMotion composes), with the reference's own rotation at
    every scan, i.e. the rotation taken as observed and the translation as free;
  - world-frame constant velocity: the step into scan a, repeated.
A window in which the scans leave the translation unobserved (vmpp_sim --observability) can only
be crossed by such an extrapolation; comparing the estimate with the body-frame one separates what
the window costs from what the odometry adds. Needs python3-numpy (Debian).

  /usr/bin/python3 examples/odometry/window_motion.py --window 127:133 --window 231:237 \\
      E1.tum R1.tum E2.tum R2.tum
"""
import argparse
import sys

import numpy as np


def quat_to_matrix(q):
    """Rotation matrix of a unit quaternion (x, y, z, w).

    >>> bool(np.allclose(quat_to_matrix([0, 0, np.sin(np.pi / 4), np.cos(np.pi / 4)]) @ [1, 0, 0], [0, 1, 0]))
    True
    """
    x, y, z, w = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def read_tum(path):
    """Positions (n×3) and rotations (n×3×3) of a TUM file 't x y z qx qy qz qw'."""
    try:
        d = np.loadtxt(path, ndmin=2)
    except (OSError, ValueError) as e:
        raise SystemExit(f"{path}: {e}")
    if d.shape[1] != 8:
        raise SystemExit(f"{path}: expected TUM lines 't x y z qx qy qz qw', got {d.shape[1]} columns")
    return d[:, 1:4], np.array([quat_to_matrix(q) for q in d[:, 4:8]])


def body_constant_motion(p, R, a, b):
    """Position at scan b extrapolated from scans a-1 and a: every step repeats the step before it
    in the body frame of its start, turned by the given rotations R (those of the reference).

    On a circular arc at constant speed, with the heading along the path, it is exact:
    >>> th = np.linspace(0, 1.5, 16); p = np.c_[np.sin(th), 1 - np.cos(th), 0 * th]
    >>> R = np.array([quat_to_matrix([0, 0, np.sin(t / 2), np.cos(t / 2)]) for t in th])
    >>> bool(np.allclose(body_constant_motion(p, R, 1, 15), p[15]))
    True
    >>> bool(np.allclose(world_constant_velocity(p, 1, 15), p[15]))
    False
    """
    prev, cur = p[a - 1].copy(), p[a].copy()
    for k in range(a, b):
        step_body = R[k - 1].T @ (cur - prev)
        prev, cur = cur, cur + R[k] @ step_body
    return cur


def world_constant_velocity(p, a, b):
    """Position at scan b with the world-frame step into scan a repeated."""
    return p[a] + (p[a] - p[a - 1]) * (b - a)


def window_errors(est, ref, a, b):
    """(reference path length a..b, estimate error, body-frame extrapolation error, world-frame
    extrapolation error), each the norm of a relative translation error in the frame of scan a, m."""
    pe, Re = est
    pr, Rr = ref
    if b >= len(pr) or b >= len(pe) or a < 1 or b <= a:
        raise SystemExit(f"window {a}:{b} does not fit trajectories of {len(pe)} and {len(pr)} scans (a >= 1, b > a)")
    truth = Rr[a].T @ (pr[b] - pr[a])
    estimate = Re[a].T @ (pe[b] - pe[a])
    body = Rr[a].T @ (body_constant_motion(pr, Rr, a, b) - pr[a])
    world = Rr[a].T @ (world_constant_velocity(pr, a, b) - pr[a])
    length = float(np.sum(np.linalg.norm(np.diff(pr[a:b + 1], axis=0), axis=1)))
    return length, *(float(np.linalg.norm(x - truth)) for x in (estimate, body, world))


def parse_window(text):
    try:
        a, b = (int(v) for v in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a window FIRST:LAST of scan indices")
    return a, b


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--window", type=parse_window, action="append", required=True,
                    help="FIRST:LAST scan indices (0-based lines of the TUM files); repeat for several")
    ap.add_argument("files", nargs="+", help="pairs ESTIMATE.tum REFERENCE.tum")
    args = ap.parse_args()
    if len(args.files) % 2:
        raise SystemExit("files come in pairs: ESTIMATE.tum REFERENCE.tum")
    pairs = [(read_tum(args.files[i]), read_tum(args.files[i + 1])) for i in range(0, len(args.files), 2)]
    print("| window | path | pairs | estimate: median [min, max] | body-frame constant motion | world-frame constant velocity |")
    print("| --- | --- | --- | --- | --- | --- |")
    for a, b in args.window:
        rows = np.array([window_errors(est, ref, a, b) for est, ref in pairs])
        e = rows[:, 1]
        print(f"| {a}:{b} | {np.median(rows[:, 0]):.2f} m | {len(rows)} | {np.median(e):.3f} m [{e.min():.3f}, {e.max():.3f}] "
              f"| {np.median(rows[:, 2]):.3f} m | {np.median(rows[:, 3]):.3f} m |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
