"""Offline tuning of noise removal, as in a notebook: render a scene once, then sweep the
density threshold d and the window σ from that one capture, and plot relMSE and time
against them (the paper's "offline tuning").

    python3 crates/python/examples/tune_density.py                 # cornell, 64², 16 spp
    python3 crates/python/examples/tune_density.py --size 16 --spp 4 --reference-spp 16

--scene takes a bundled name or a scene folder. Writes the capture, a reference,
sweep.csv and tune.png under --out.
"""

import argparse
import csv
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # a file, no window: this also runs in CI
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import piaf  # noqa: E402


def int_list(text):
    return [int(v) for v in text.split(",") if v]


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scene", default="cornell")
    p.add_argument("--size", type=int, default=64, help="width and height in pixels")
    p.add_argument("--spp", type=int, default=16)
    p.add_argument(
        "--reference-spp",
        type=int,
        default=512,
        help="samples per pixel of the path-traced reference (another seed)",
    )
    p.add_argument("--densities", type=int_list, default=[0, 1, 2, 4, 8, 16])
    p.add_argument("--sigmas", type=int_list, default=[5, 11, 21])
    p.add_argument("--out", type=Path, default=Path("out/tune"))
    a = p.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)

    size = dict(width=a.size, height=a.size)
    t0 = time.perf_counter()
    capture = piaf.render(a.scene, a.out / "scene.capture", spp=a.spp, seed=1, **size)
    render_s = time.perf_counter() - t0
    reference = piaf.render(
        a.scene, a.out / "reference.capture", spp=a.reference_spp, seed=2, **size
    ).radiance
    print(f"rendered {capture} in {render_s:.2f} s; reference {a.reference_spp} spp")

    def rel_mse(image):
        return piaf.metrics(image, reference)["metrics"]["rel_mse"]

    rows = [("path traced", 0, 0, 0.0, rel_mse(capture.radiance))]
    for sigma in a.sigmas:
        for d in a.densities:
            t = time.perf_counter()
            image = capture.filter(density=d, sigma=sigma)  # one capture, many settings
            seconds = time.perf_counter() - t
            rows.append(("piaf", sigma, d, seconds, rel_mse(image)))
            print(f"σ = {sigma:3d}  d = {d:3d}  {seconds:7.3f} s  relMSE {rows[-1][4]:.5f}")

    with open(a.out / "sweep.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["method", "sigma", "density", "seconds", "rel_mse"])
        w.writerows(rows)

    fig, (ax_err, ax_time) = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    x = np.arange(len(a.densities))
    for sigma in a.sigmas:
        mine = [r for r in rows if r[0] == "piaf" and r[1] == sigma]
        ax_err.plot(x, [r[4] for r in mine], marker="o", label=f"σ = {sigma}")
        ax_time.plot(x, [r[3] for r in mine], marker="o", label=f"σ = {sigma}")
    ax_err.axhline(rows[0][4], color="grey", linestyle="--", label="path traced")
    for ax in (ax_err, ax_time):
        ax.set_xticks(x, [str(d) for d in a.densities])
        ax.set_xlabel("density threshold d (0: no outliers flagged)")
        ax.legend()
    ax_err.set_ylabel("relMSE against the reference")
    ax_err.set_yscale("log")
    ax_time.set_ylabel("noise removal + filter, seconds")
    fig.suptitle(
        f"{a.scene}, {a.size}², {a.spp} spp (render {render_s:.2f} s), "
        f"reference {a.reference_spp} spp"
    )
    fig.savefig(a.out / "tune.png", dpi=100)
    best = min((r for r in rows if r[0] == "piaf"), key=lambda r: r[4])
    print(f"best: σ = {best[1]}, d = {best[2]} (relMSE {best[4]:.5f}); wrote {a.out / 'tune.png'}")
    return best


if __name__ == "__main__":
    main()
