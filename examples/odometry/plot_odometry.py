#!/usr/bin/python3
"""Plot of a vmpp_lo or vmpp_lio run: the estimated trajectory against the reference (top view, after
the same least-squares SE(3) alignment the ATE uses) and, with --map (vmpp_lio), a top view of the
map's converged voxels coloured by their father plane, or without it the position error at every
scan. Needs python3-matplotlib and python3-numpy (Debian)."""
import argparse

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def read_tum(path):
    d = np.loadtxt(path, ndmin=2)
    return d[:, 0], d[:, 1:4]


def alignment(est, ref):
    """Rigid least-squares alignment of est onto ref (Kabsch/Umeyama without scale): x -> r x + t."""
    me, mr = est.mean(0), ref.mean(0)
    u, _, vt = np.linalg.svd((ref - mr).T @ (est - me))
    s = np.eye(3)
    s[2, 2] = np.sign(np.linalg.det(u @ vt))
    r = u @ s @ vt
    return r, mr - r @ me


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--trajectory", required=True)
    ap.add_argument("--ground-truth", required=True)
    ap.add_argument("--map", help="vmpp_lio --map-out CSV; without it the second panel is the error per scan")
    ap.add_argument("--label", default="vmpp_lio", help="the estimate's name in the legend")
    ap.add_argument("--reference-label", default="ground truth", help="the reference's name in the legend")
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    times, est = read_tum(a.trajectory)
    _, gt = read_tum(a.ground_truth)
    if len(est) != len(gt):
        raise SystemExit("%s: %d poses, %s: %d" % (a.trajectory, len(est), a.ground_truth, len(gt)))
    r, t = alignment(est, gt)
    est = (r @ est.T).T + t
    err = np.linalg.norm(est - gt, axis=1)
    fig, ax = plt.subplots(1, 2, figsize=(14, 6))
    ax[0].plot(gt[:, 0], gt[:, 1], "k-", lw=2, label=a.reference_label)
    ax[0].plot(est[:, 0], est[:, 1], "r--", lw=1.2, label=a.label)
    ax[0].set_title("trajectory (ATE RMSE %.3f m, max %.3f m)" % (np.sqrt((err ** 2).mean()), err.max()))
    ax[0].axis("equal")
    ax[0].legend()
    ax[0].set_xlabel("x [m]")
    ax[0].set_ylabel("y [m]")
    if a.map is None:
        ax[1].plot(times - times[0], err, "r-", lw=1)
        ax[1].set_title("position error after alignment (%d scans)" % len(err))
        ax[1].set_xlabel("time since the first scan [s]")
        ax[1].set_ylabel("error [m]")
        ax[1].grid(True, alpha=0.3)
    else:
        vox = np.genfromtxt(a.map, delimiter=",", skip_header=1, ndmin=2)
        if len(vox):
            xyz = (r @ vox[:, :3].T).T + t  # into the ground-truth frame, like the trajectory
            walls = np.abs(vox[:, 4]) < 0.5  # near-vertical planes: what a top view shows
            fathers, idx = np.unique(vox[walls, 3].astype(np.int64), return_inverse=True)
            rng = np.random.default_rng(0)
            colours = rng.random((len(fathers), 3)) * 0.85
            ax[1].scatter(xyz[walls, 0], xyz[walls, 1], c=colours[idx], s=5, marker="s", linewidths=0)
            ax[1].plot(gt[:, 0], gt[:, 1], color="0.8", lw=0.8)
            ax[1].set_title("walls from above: %d voxels coloured by father (%d of %d fathers)"
                            % (walls.sum(), len(fathers), len(np.unique(vox[:, 3]))))
        ax[1].axis("equal")
        ax[1].set_xlabel("x [m]")
    fig.tight_layout()
    fig.savefig(a.out, dpi=110)


if __name__ == "__main__":
    main()
