#!/usr/bin/python3
"""Plot of a vmpp_lio run: the estimated trajectory against the ground truth (top view, after the
same least-squares SE(3) alignment the ATE uses), and a top view of the map's converged voxels
coloured by their father plane. Needs python3-matplotlib and python3-numpy (Debian)."""
import argparse

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def read_tum(path):
    d = np.loadtxt(path, ndmin=2)
    return d[:, 1:4]


def align(est, ref):
    """Rigid least-squares alignment of est onto ref (Kabsch/Umeyama without scale)."""
    me, mr = est.mean(0), ref.mean(0)
    u, _, vt = np.linalg.svd((ref - mr).T @ (est - me))
    s = np.eye(3)
    s[2, 2] = np.sign(np.linalg.det(u @ vt))
    r = u @ s @ vt
    return (r @ (est - me).T).T + mr


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--trajectory", required=True)
    ap.add_argument("--ground-truth", required=True)
    ap.add_argument("--map", required=True)
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    est, gt = read_tum(a.trajectory), read_tum(a.ground_truth)
    est = align(est, gt)
    err = np.linalg.norm(est - gt, axis=1)
    vox = np.genfromtxt(a.map, delimiter=",", skip_header=1, ndmin=2)
    fig, ax = plt.subplots(1, 2, figsize=(14, 6))
    ax[0].plot(gt[:, 0], gt[:, 1], "k-", lw=2, label="ground truth")
    ax[0].plot(est[:, 0], est[:, 1], "r--", lw=1.2, label="vmpp_lio")
    ax[0].set_title("trajectory (ATE RMSE %.3f m, max %.3f m)" % (np.sqrt((err ** 2).mean()), err.max()))
    ax[0].axis("equal")
    ax[0].legend()
    ax[0].set_xlabel("x [m]")
    ax[0].set_ylabel("y [m]")
    if len(vox):
        fathers, idx = np.unique(vox[:, 3].astype(np.int64), return_inverse=True)
        rng = np.random.default_rng(0)
        colours = rng.random((len(fathers), 3)) * 0.8
        order = np.argsort(vox[:, 2])
        ax[1].scatter(vox[order, 0], vox[order, 1], c=colours[idx[order]], s=2, marker="s", linewidths=0)
        ax[1].set_title("converged voxels by father plane (%d voxels, %d fathers)" % (len(vox), len(fathers)))
    ax[1].axis("equal")
    ax[1].set_xlabel("x [m]")
    fig.tight_layout()
    fig.savefig(a.out, dpi=110)


if __name__ == "__main__":
    main()
