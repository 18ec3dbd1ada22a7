"""Work-precision of stiff integrators on exactly the problems roadrec integrates.

scipy's Radau, BDF and LSODA (through ``roadrec.Problem``: roadrec's right-hand side, its
central-difference Jacobian, its initial state and output map) beside roadrec's own BDF,
ESDIRK34 and TR-BDF2 (diffsol), on

* ``corner``: the MacPherson corner over ISO C (``roadrec simulate``'s problem), and
* ``pair``: the MacPherson test corner, an identical recovery corner and the controller
  (``roadrec cosim``'s problem, the thesis's gains).

Every solver gets the same tolerances: rtol, and atol per state as roadrec sets it (positions
at atol, velocities at atol too). roadrec's integrators stop at every sample (the linearly held
road has a kink there); scipy's run so too (one ``solve_ivp`` per sample interval) and, marked
``free``, across the samples with interpolated output. The error is the RMS difference of the recorded body and
wheel accelerations (corner) or of the recovered road (pair) from roadrec's reference (BDF at
rtol = atol = 1e-10), relative to its RMS, on the sample grid. Work is wall time and the
deterministic counts: right-hand-side evaluations (those inside Jacobians included: scipy's
through the problem's central differences, 2 n each; roadrec's by forward differences, n each)
and Jacobians. scipy's wall time includes Python's per-call overhead, roadrec's does not.

    python crates/python/examples/work_precision.py --length-m 5 --out work_precision

writes ``work_precision.csv`` and, with matplotlib, ``work_precision.png``.
"""

import argparse
import csv
import os
import time

import numpy as np

import roadrec

TOLERANCES = [1e-4, 1e-5, 1e-6, 1e-7, 1e-8]
# (method, stop at every sample): roadrec's integrators stop at every sample
SCIPY = [("Radau", True), ("BDF", True), ("LSODA", True), ("Radau", False), ("BDF", False)]
ROADREC = ["bdf", "esdirk34", "tr-bdf2"]


def relative_rms(values, reference):
    return float(np.sqrt(np.mean((values - reference) ** 2)) / np.sqrt(np.mean(reference**2)))


def error(problem_kind, out, reference):
    if problem_kind == "corner":
        return max(relative_rms(out[c], reference[c]) for c in ("body_acc_mps2", "wheel_acc_mps2"))
    return relative_rms(out["road_m"], reference["road_m"])


def points(problem_kind, p, reference):
    rows = []
    for rtol in TOLERANCES:
        for method, per_sample in SCIPY:
            solver = f"scipy {method}" + ("" if per_sample else " free")
            try:
                out = p.solve_ivp(method=method, rtol=rtol, atol=rtol, stop_at_samples=per_sample)
                e = error(problem_kind, out, reference)
            except RuntimeError as failure:
                print(f"{solver} rtol {rtol:.0e}: {failure}")
                continue
            counts = out["counts"]
            row = {"problem": problem_kind, "solver": solver, "rtol": rtol, "wall_time_s": out["wall_time_s"],
                   "rhs_evaluations": counts["rhs"] + counts["rhs_in_jacobians"], "jacobians": counts["jacobians"], "steps": "", "error": e}
            wall = out["wall_time_s"]
            rows.append(row)
            print(f"{problem_kind:7s} {row['solver']:18s} rtol {rtol:.0e}: error {row['error']:.2e}, {row['rhs_evaluations']} rhs, {row['jacobians']} jac, {wall:.2f} s", flush=True)
        for method in ROADREC:
            run = p.solve(method=method, rtol=rtol, atol=rtol, velocity_atol_scale_per_s=1.0)
            s = run["statistics"]
            row = {"problem": problem_kind, "solver": f"roadrec {method}", "rtol": rtol, "wall_time_s": run["wall_time_s"],
                   "rhs_evaluations": s["number_of_rhs_evaluations"], "jacobians": s["number_of_jacobian_evaluations"],
                   "steps": s["number_of_steps"], "error": error(problem_kind, run, reference)}
            rows.append(row)
            print(f"{problem_kind:7s} {row['solver']:18s} rtol {rtol:.0e}: error {row['error']:.2e}, {row['rhs_evaluations']} rhs, {row['jacobians']} jac, {row['wall_time_s']:.2f} s", flush=True)
    return rows


def plot(rows, path):
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib is not installed: no plot (pip install matplotlib)")
        return
    kinds = sorted({r["problem"] for r in rows})
    fig, axes = plt.subplots(len(kinds), 2, figsize=(11, 4.2 * len(kinds)), squeeze=False)
    for i, kind in enumerate(kinds):
        for j, (work, label) in enumerate((("rhs_evaluations", "right-hand-side evaluations"), ("wall_time_s", "wall time, s"))):
            ax = axes[i][j]
            for solver in dict.fromkeys(r["solver"] for r in rows if r["problem"] == kind):
                pts = [r for r in rows if r["problem"] == kind and r["solver"] == solver and np.isfinite(r["error"]) and r["error"] > 0]
                if not pts:
                    continue
                style = "-o" if solver.startswith("roadrec") else "--s"
                ax.loglog([r[work] for r in pts], [r["error"] for r in pts], style, label=solver)
                for r in pts:
                    ax.annotate(f"{r['rtol']:.0e}", (r[work], r["error"]), fontsize=6, xytext=(2, 2), textcoords="offset points")
            ax.set_xlabel(label)
            ax.set_ylabel("error, relative RMS" + (" (accelerations)" if kind == "corner" else " (recovered road)"))
            ax.set_title(f"{kind}: MacPherson" + (" corner" if kind == "corner" else " pair"))
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    print(f"wrote {path}")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--length-m", type=float, default=5.0, help="road length at 10 m/s (default 5 m = 0.5 s)")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--out", default="work_precision", help="output directory")
    a = parser.parse_args()
    os.makedirs(a.out, exist_ok=True)
    road = roadrec.road.generate(road_class="C", length_m=a.length_m, seed=a.seed)
    rows = []
    for kind, options in (("corner", {"model": "macpherson"}), ("pair", {"test_model": "macpherson", "recovery_model": "macpherson"})):
        p = roadrec.problem(road, **options)
        reference = p.solve()
        print(f"{kind}: {p.n} states, {p.samples} samples; reference in {reference['wall_time_s']:.2f} s ({reference['statistics']['number_of_steps']} steps)", flush=True)
        rows += points(kind, p, reference)
    path = os.path.join(a.out, "work_precision.csv")
    with open(path + ".tmp", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=["problem", "solver", "rtol", "error", "rhs_evaluations", "jacobians", "steps", "wall_time_s"])
        writer.writeheader()
        writer.writerows(rows)
    os.replace(path + ".tmp", path)
    print(f"wrote {path}")
    plot(rows, os.path.join(a.out, "work_precision.png"))


if __name__ == "__main__":
    main()
