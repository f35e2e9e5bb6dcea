#!/usr/bin/python3
"""Runs vmpp_lo or vmpp_lio on simulated scenes over many seeds, and compares settings seed by seed.

One run of an odometry on one seed says little where the outcome is sensitive to small changes of
the input (README, "vmpp_lo on the simulator": the rosette corridor). This script runs every
combination of --scene, --lidar, --seeds and --config, two or more at a time, and reports for each
configuration the median of a summary field (default ate_rmse_m) with its 95 % confidence interval,
how many seeds stay within --tracked, and, for every configuration after the first, a paired
comparison with the first: on how many seeds it is better or worse, the two-sided sign test's p,
and the median ratio. It writes every run's summary and log under --out, a CSV of all runs, and
with --plot a PNG (python3-matplotlib).

  /usr/bin/python3 examples/odometry/sim_campaign.py --app build/examples/odometry/vmpp_lo \\
      --scene corridor --lidar rosette --seeds 1-24 --out campaign \\
      --config default= --config no-retry="--retry-inlier-ratio 0" --plot campaign/ate.png

Each run is `APP --scene S --lidar L --seed N --summary FILE COMMON CONFIG`, started in a scratch
folder of its own that is removed after it (vmpp_lio writes its trajectory, map and plot to the
working folder, and runs side by side would overwrite each other's), so give any path in COMMON
or CONFIG as an absolute one. A run that exits non-zero or writes no summary is reported with its
log and makes the script exit with 1. Standard library only, but for --plot.
"""
import argparse
import csv
import json
import math
import os
import shlex
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor, as_completed


def parse_seeds(text):
    """'1-8', '1,3,5' or '1-4,10' -> a sorted list of distinct non-negative integers.

    >>> parse_seeds("1-4,10,3")
    [1, 2, 3, 4, 10]
    """
    seeds = set()
    for part in text.split(","):
        part = part.strip()
        try:
            if "-" in part:
                lo, hi = (int(x) for x in part.split("-", 1))
                if lo > hi:
                    raise ValueError
                seeds.update(range(lo, hi + 1))
            else:
                seeds.add(int(part))
        except ValueError:
            raise argparse.ArgumentTypeError(f"--seeds: '{part}' is not a seed or a range like 1-8") from None
    if not seeds or min(seeds) < 0:
        raise argparse.ArgumentTypeError("--seeds: give non-negative seeds, e.g. 1-8")
    return sorted(seeds)


def parse_config(text):
    """'NAME=ARGS' -> (NAME, [args])."""
    name, sep, args = text.partition("=")
    name = name.strip()
    if not sep or not name or any(c in name for c in "/\\ "):
        raise argparse.ArgumentTypeError(f"--config: '{text}' is not NAME=ARGS (a name without spaces or slashes)")
    try:
        return name, shlex.split(args)
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"--config {name}: {e}") from None


def binomial_cdf(k, n):
    """P(X <= k) for X ~ Binomial(n, 1/2).

    >>> binomial_cdf(0, 2), binomial_cdf(1, 2), round(binomial_cdf(6, 24), 6)
    (0.25, 0.75, 0.011328)
    """
    return sum(math.comb(n, i) for i in range(0, k + 1)) / 2.0 ** n


def sign_test_p(better, worse):
    """Two-sided exact sign test of better against worse (ties left out).

    >>> sign_test_p(0, 2), sign_test_p(3, 3), round(sign_test_p(2, 10), 4)
    (0.5, 1.0, 0.0386)
    """
    n = better + worse
    if n == 0:
        return 1.0
    return min(1.0, 2.0 * binomial_cdf(min(better, worse), n))


def median(values):
    v = sorted(values)
    n = len(v)
    return float("nan") if n == 0 else (v[n // 2] if n % 2 else 0.5 * (v[n // 2 - 1] + v[n // 2]))


def median_ci(values, level=0.95):
    """Distribution-free confidence interval of the median: order statistics v[k-1], v[n-k] with k the
    largest rank such that P(Binomial(n, 1/2) <= k - 1) <= (1 - level) / 2. None below 6 values (no
    such k exists at 95 %). The ranks agree with the usual tables: for 24 values the 7th and 18th, for
    8 the smallest and the largest.

    >>> median_ci(range(1, 25)), median_ci(range(1, 9)), median_ci(range(1, 6))
    ((7, 18), (1, 8), None)
    """
    v = sorted(values)
    n = len(v)
    alpha = (1.0 - level) / 2.0
    k = 0
    while k + 1 <= n and binomial_cdf(k, n) <= alpha:
        k += 1
    if k == 0:
        return None
    return v[k - 1], v[n - k]


def fmt(x):
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    return f"{x:.4g}"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--app", required=True, help="vmpp_lo or vmpp_lio (any program taking --scene --lidar --seed --summary)")
    ap.add_argument("--scene", action="append", required=True, help="simulated scene; repeat for several")
    ap.add_argument("--lidar", action="append", help="spinning or rosette; repeat for several (default spinning)")
    ap.add_argument("--seeds", type=parse_seeds, required=True, help="e.g. 1-8 or 1,3,5")
    ap.add_argument("--config", type=parse_config, action="append",
                    help="NAME=ARGS, extra arguments of one configuration; repeat to compare (the first is the "
                         "baseline); default one configuration 'default' with none")
    ap.add_argument("--common-args", default="", help="arguments given to every run (e.g. '--duration 20')")
    ap.add_argument("--out", required=True, help="folder for the runs' summaries and logs, and results.csv")
    ap.add_argument("--jobs", type=int, default=2, help="runs at a time (default 2)")
    ap.add_argument("--metric", default="ate_rmse_m", help="summary field compared (default ate_rmse_m)")
    ap.add_argument("--tracked", type=float, default=0.1,
                    help="a run counts as tracked where the metric is at most this (default 0.1)")
    ap.add_argument("--resume", action="store_true", help="keep the runs whose summary is already in --out")
    ap.add_argument("--plot", help="PNG: the metric of every seed per configuration, paired seeds joined")
    a = ap.parse_args()

    if not (os.path.isfile(a.app) and os.access(a.app, os.X_OK)):
        sys.exit(f"sim_campaign: --app {a.app}: not an executable file")
    if a.jobs < 1:
        sys.exit("sim_campaign: --jobs must be >= 1")
    configs = a.config or [("default", [])]
    names = [c[0] for c in configs]
    if len(set(names)) != len(names):
        sys.exit("sim_campaign: two --config share a name: " + ", ".join(names))
    try:
        common = shlex.split(a.common_args)
    except ValueError as e:
        sys.exit(f"sim_campaign: --common-args: {e}")
    lidars = a.lidar or ["spinning"]
    os.makedirs(a.out, exist_ok=True)

    # The runs start in scratch folders, so the program is named by an absolute path (a bare name is
    # looked up on PATH as before).
    app = os.path.abspath(a.app) if os.sep in a.app else a.app
    runs = []  # (config, scene, lidar, seed, argv, summary path, log path)
    for name, extra in configs:
        os.makedirs(os.path.join(a.out, name), exist_ok=True)
        for scene in a.scene:
            for lidar in lidars:
                for seed in a.seeds:
                    stem = os.path.abspath(os.path.join(a.out, name, f"{scene}_{lidar}_s{seed}"))
                    argv = [app, "--scene", scene, "--lidar", lidar, "--seed", str(seed), "--summary",
                            stem + ".json"] + common + extra
                    runs.append((name, scene, lidar, seed, argv, stem + ".json", stem + ".log"))

    def run(r):
        argv, summary, log = r[4], r[5], r[6]
        if a.resume and os.path.exists(summary):
            return r, 0, True
        if os.path.exists(summary):
            os.remove(summary)
        with open(log, "w") as f:
            f.write(" ".join(shlex.quote(x) for x in argv) + "\n")
            f.flush()
            with tempfile.TemporaryDirectory(prefix="sim_campaign_") as scratch:
                rc = subprocess.run(argv, stdout=f, stderr=subprocess.STDOUT, cwd=scratch).returncode
        return r, rc, False

    results = {}  # (config, scene, lidar, seed) -> summary dict or None
    failed = []
    t0 = time.time()
    done = 0
    with ThreadPoolExecutor(max_workers=a.jobs) as pool:
        futures = [pool.submit(run, r) for r in runs]
        for fut in as_completed(futures):
            r, rc, kept = fut.result()
            done += 1
            key = r[:4]
            summary = None
            if rc == 0 and os.path.exists(r[5]):
                try:
                    with open(r[5]) as f:
                        summary = json.load(f)
                except ValueError as e:
                    failed.append((key, f"{r[5]}: not JSON ({e})"))
            else:
                failed.append((key, f"exit {rc}, see {r[6]}"))
            results[key] = summary
            el = time.time() - t0
            sys.stderr.write(f"\r[sim_campaign] {done}/{len(runs)} runs{' (kept)' if kept else ''}, "
                             f"{len(failed)} failed, {int(el // 60)} min {int(el % 60):02d} s   ")
            sys.stderr.flush()
    sys.stderr.write("\n")

    def value(key):
        s = results.get(key)
        if s is None or a.metric not in s:
            return None
        v = s[a.metric]
        return float(v) if isinstance(v, (int, float)) else None

    with open(os.path.join(a.out, "results.csv"), "w", newline="") as f:
        w = csv.writer(f)
        fields = [x for x in ("ate_rmse_m", "end_error_m", "end_drift_pct", "end_error_deg", "max_rotation_error_deg",
                              "rpe_rmse_deg", "unsure_scans", "ms_per_scan_median", "peak_rss_mb") if x != a.metric]
        w.writerow(["config", "scene", "lidar", "seed", "status", a.metric, "tracked"] + fields)
        for r in runs:
            key = r[:4]
            s = results.get(key)
            v = value(key)
            w.writerow(list(key) + ["ok" if s is not None else "failed", "" if v is None else v,
                                    "" if v is None else int(v <= a.tracked)] +
                       ["" if s is None or x not in s else s[x] for x in fields])

    print(f"{a.metric} over seeds {a.seeds[0]}-{a.seeds[-1]} ({len(a.seeds)}); tracked: {a.metric} <= {a.tracked}")
    print("| config | scene | lidar | runs | tracked | median [95 % CI] | mean | min | max |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for name in names:
        for scene in a.scene:
            for lidar in lidars:
                v = [x for x in (value((name, scene, lidar, s)) for s in a.seeds) if x is not None]
                ci = median_ci(v)
                ci_text = f"[{fmt(ci[0])}, {fmt(ci[1])}]" if ci else "[-]"
                mean = sum(v) / len(v) if v else float("nan")
                print(f"| {name} | {scene} | {lidar} | {len(v)} | {sum(x <= a.tracked for x in v)} | "
                      f"{fmt(median(v))} {ci_text} | {fmt(mean)} | {fmt(min(v) if v else None)} | "
                      f"{fmt(max(v) if v else None)} |")
    if len(names) > 1:
        print()
        print(f"paired against {names[0]} (lower {a.metric} is better; equal within 1e-4):")
        print("| config | scene | lidar | pairs | better | worse | equal | sign test p | median ratio |")
        print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
        for name in names[1:]:
            for scene in a.scene:
                for lidar in lidars:
                    better = worse = equal = 0
                    ratios = []
                    for s in a.seeds:
                        b, c = value((names[0], scene, lidar, s)), value((name, scene, lidar, s))
                        if b is None or c is None:
                            continue
                        if abs(c - b) <= 1e-4:
                            equal += 1
                        elif c < b:
                            better += 1
                        else:
                            worse += 1
                        if b > 0:
                            ratios.append(c / b)
                    print(f"| {name} | {scene} | {lidar} | {better + worse + equal} | {better} | {worse} | {equal} | "
                          f"{sign_test_p(better, worse):.3g} | {fmt(median(ratios))} |")

    if a.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        panels = [(scene, lidar) for scene in a.scene for lidar in lidars]
        cols = min(4, len(panels))
        rows = (len(panels) + cols - 1) // cols
        width = max(3.5, 1.1 * len(names) + 1.5)
        fig, axes = plt.subplots(rows, cols, figsize=(width * cols, 3.6 * rows), squeeze=False)
        for ax in axes.flat[len(panels):]:
            ax.set_visible(False)
        for ax, (scene, lidar) in zip(axes.flat, panels):
            for s in a.seeds:
                ys = [value((name, scene, lidar, s)) for name in names]
                xs = [i for i, y in enumerate(ys) if y is not None]
                ax.plot(xs, [ys[i] for i in xs], "-o", color="tab:blue", alpha=0.35, markersize=4)
            for i, name in enumerate(names):
                v = [x for x in (value((name, scene, lidar, s)) for s in a.seeds) if x is not None]
                if v:
                    ax.plot([i - 0.25, i + 0.25], [median(v)] * 2, color="black", linewidth=2)
            ax.axhline(a.tracked, color="tab:red", linestyle="--", linewidth=1, label=f"tracked: <= {a.tracked}")
            ax.set_xticks(range(len(names)))
            ax.set_xticklabels(names, rotation=20)
            ax.set_xlim(-0.5, len(names) - 0.5)
            positive = [value((n, scene, lidar, s)) for n in names for s in a.seeds]
            if all(x is None or x > 0 for x in positive) and any(x is not None for x in positive):
                ax.set_yscale("log")
            ax.set_ylabel(a.metric)
            ax.set_title(f"{scene}, {lidar}: {len(a.seeds)} seeds (bar: median)", fontsize=10)
            ax.legend(loc="best", fontsize=8)
        fig.tight_layout()
        fig.savefig(a.plot, dpi=110)
        print(f"wrote {a.plot}")

    if failed:
        for key, why in sorted(failed):
            print(f"failed: {key[0]} {key[1]} {key[2]} seed {key[3]}: {why}", file=sys.stderr)
        sys.exit(1)


if __name__ == "__main__":
    main()
