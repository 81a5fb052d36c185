"""A thickness sweep of the New Wass bow in level ice, against Lindqvist (1989).

    pip install ./crates/icetank-py matplotlib       # once, from the repository root
    python examples/python/thickness_sweep.py        # smoke: 3 runs, about 15 min each on 2 cores

Writes runs/wass-thickness-sweep/ (one run per thickness, sweep.csv) and
runs/wass-thickness-sweep/thickness_sweep.png. Finished runs are reused when run again.
Options: --preset, --thickness 0.02,0.03,0.04, --threads, and --set key=value for any case key
(a short try: --set run.duration=1.0 --set run.window=[0.5,1.0]).
"""

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import icetank  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--preset", default="smoke")
    p.add_argument("--thickness", default="0.02,0.03,0.04", help="ice thicknesses, m")
    p.add_argument("--threads", type=int, default=None)
    p.add_argument("--out", default="runs/wass-thickness-sweep")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="any other case key")
    a = p.parse_args()

    fixed = {}
    for s in a.set:
        key, _, value = s.partition("=")
        try:
            fixed[key] = float(value)
        except ValueError:
            # [a,b] lists of numbers, else the text itself
            if value.startswith("[") and value.endswith("]"):
                fixed[key] = [float(x) for x in value[1:-1].split(",")]
            else:
                fixed[key] = value
    thicknesses = [float(h) for h in a.thickness.split(",")]
    case = icetank.load_case(ROOT / "cases" / "wass" / "base-level.toml", preset=a.preset, set=fixed)

    table = icetank.sweep(case, set={"ice.thickness": thicknesses}, out=a.out, threads=a.threads)
    h = table["value"]
    lo, hi = table["mean_ci95_lo_n"], table["mean_ci95_hi_n"]

    # Lindqvist from each run's own inputs (the same numbers sweep.csv holds in lindqvist_n).
    fine = np.linspace(min(h) * 0.8, max(h) * 1.1, 30)
    curve = [icetank.lindqvist(case, set={"ice.thickness": float(x)})["r_ice_n"] for x in fine]

    fig, ax = plt.subplots(figsize=(6, 4))
    ax.errorbar(h * 1e3, table["mean_n"], yerr=[table["mean_n"] - lo, hi - table["mean_n"]], fmt="o",
                capsize=3, label=f"icetank ({a.preset}), mean ice resistance, 95 % interval")
    ax.plot(fine * 1e3, curve, "k--", label="Lindqvist (1989)")
    ax.set_xlabel("ice thickness h (mm)")
    ax.set_ylabel("mean ice resistance (N)")
    ax.set_title(f"{case.name}: thickness sweep")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    png = table.dir / "thickness_sweep.png"
    fig.savefig(png, dpi=120)
    for x, m, l in zip(h, table["mean_n"], table["lindqvist_n"]):
        print(f"h = {x:.3f} m: icetank {m:8.2f} N, Lindqvist {l:8.2f} N")
    print(png)


if __name__ == "__main__":
    main()
