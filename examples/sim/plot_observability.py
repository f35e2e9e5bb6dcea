#!/usr/bin/python3
"""Plot of vmpp_sim --observability: per sweep, the Cramér–Rao bound of the least certain rotation
and position from the exact scene, with the sweeps that leave a direction unobserved shaded; with
--estimate and --reference (TUM files, e.g. vmpp_lo --out and --reference-out), an odometry's
position error on the same time axis, so that its errors can be set against what the sweeps could
see. Needs python3-matplotlib and python3-numpy (Debian)."""
import argparse
import csv

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def read_observability(path):
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise SystemExit(f"{path}: no scans")
    try:
        t = np.array([float(r["t_s"]) for r in rows])
        rot = np.array([float(r["rotation_bound_deg"]) for r in rows])
        trans = np.array([float(r["translation_bound_m"]) for r in rows])
        free = np.array([int(r["unobservable"]) for r in rows])
    except (KeyError, ValueError) as e:
        raise SystemExit(f"{path}: not a vmpp_sim --observability file ({e})")
    return t, rot, trans, free


def read_tum(path):
    d = np.loadtxt(path, ndmin=2)
    if d.shape[1] != 8:
        raise SystemExit(f"{path}: expected TUM lines 't x y z qx qy qz qw'")
    return d[:, 0], d[:, 1:4]


def shade(ax, t, free):
    """Shades each run of sweeps with an unobserved direction."""
    dt = np.median(np.diff(t)) if len(t) > 1 else 0.1
    i = 0
    while i < len(t):
        if free[i] > 0:
            j = i
            while j + 1 < len(t) and free[j + 1] > 0:
                j += 1
            ax.axvspan(t[i] - dt / 2, t[j] + dt / 2, color="tab:red", alpha=0.25, lw=0)
            i = j + 1
        else:
            i += 1


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("csv", help="vmpp_sim --observability output")
    ap.add_argument("png", help="plot to write")
    ap.add_argument("--estimate", help="an odometry's trajectory (TUM), in the reference's frame")
    ap.add_argument("--reference", help="the reference trajectory (TUM) for --estimate")
    ap.add_argument("--title", default="")
    a = ap.parse_args()
    if (a.estimate is None) != (a.reference is None):
        raise SystemExit("--estimate and --reference go together")
    t, rot, trans, free = read_observability(a.csv)
    panels = 3 if a.estimate else 2
    fig, axes = plt.subplots(panels, 1, sharex=True, figsize=(10, 2.6 * panels))
    # A free direction reads about the vague prior's σ (100 m, 100 rad); plot it at the top.
    axes[0].semilogy(t, rot, lw=0.8, color="tab:blue")
    axes[0].set_ylabel("rotation bound, °")
    axes[1].semilogy(t, np.minimum(trans, 10.0), lw=0.8, color="tab:green")
    axes[1].set_ylabel("position bound, m\n(free: drawn at 10)")
    for ax in axes[:2]:
        shade(ax, t, free)
        ax.grid(True, which="both", alpha=0.3)
    if a.estimate:
        te, pe = read_tum(a.estimate)
        tr, pr = read_tum(a.reference)
        n = min(len(te), len(tr))
        if n == 0:
            raise SystemExit(f"{a.estimate}: no poses")
        err = pe[:n] - pr[:n]
        axes[2].plot(te[:n], np.linalg.norm(err, axis=1), lw=0.8, color="black", label="|error|")
        for k, name in enumerate("xyz"):
            axes[2].plot(te[:n], np.abs(err[:, k]), lw=0.6, label=f"|{name}|")
        axes[2].set_ylabel("position error, m")
        axes[2].legend(loc="upper left", fontsize=8, ncol=4)
        shade(axes[2], t, free)
        axes[2].grid(True, alpha=0.3)
    axes[-1].set_xlabel("time, s (shaded: a direction no sweep observes)")
    n_free = int((free > 0).sum())
    fig.suptitle(a.title or f"{a.csv}: {n_free} of {len(t)} sweeps leave a direction unobserved")
    fig.tight_layout()
    fig.savefig(a.png, dpi=110)


if __name__ == "__main__":
    main()
