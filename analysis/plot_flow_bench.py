#!/usr/bin/python3
"""Plot the flow benchmark's CSV (veinmorph bench flow --csv FILE): max error in w against
median wall time, log-log, one panel per design, one line per integrator (dt varies along
it); and, when present, the scaling rows (time against node count).

usage: /usr/bin/python3 analysis/plot_flow_bench.py flow_bench.csv [out.png]
"""
import csv
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def main():
    if len(sys.argv) > 1 and sys.argv[1] in ("-h", "--help"):
        print(__doc__.strip())
        return
    path = sys.argv[1] if len(sys.argv) > 1 else "flow_bench.csv"
    out = sys.argv[2] if len(sys.argv) > 2 else path.rsplit(".", 1)[0] + ".png"
    rows = list(csv.DictReader(open(path)))
    acc = [r for r in rows if r["section"] == "accuracy"]
    scal = [r for r in rows if r["section"] == "scaling"]
    designs = sorted({r["design"] for r in acc})
    ncol = len(designs) + (1 if scal else 0)
    fig, axes = plt.subplots(1, max(ncol, 1), figsize=(5.5 * max(ncol, 1), 4.5), squeeze=False)
    floor = 1e-16  # exact's own error is 0: draw it at the floor
    for ax, d in zip(axes[0], designs):
        for integ in dict.fromkeys(r["integrator"] for r in acc if r["design"] == d):
            pts = [r for r in acc if r["design"] == d and r["integrator"] == integ]
            t = [float(r["median_s"]) for r in pts]
            e = [max(float(r["max_err"]), floor) for r in pts]
            ax.loglog(t, e, "o-" if len(pts) > 1 else "s", label=integ)
        ax.set_xlabel("median wall time, t = 0..100 [s]")
        ax.set_ylabel("max |w - w_exact|")
        ax.set_title(d)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    if scal:
        ax = axes[0][-1]
        for integ in dict.fromkeys(r["integrator"] for r in scal):
            pts = [r for r in scal if r["integrator"] == integ]
            ax.loglog([int(r["n_nodes"]) for r in pts], [float(r["median_s"]) for r in pts],
                      "o-", label=integ)
        ax.set_xlabel("nodes")
        ax.set_ylabel("wall time, t = 0..100 [s]")
        ax.set_title("scaling (uniform R = 0.2)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    print("wrote", out)


if __name__ == "__main__":
    main()
