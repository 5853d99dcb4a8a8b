"""Benchmark (not a test) of the Ray farm on this machine: a K-worker farm against one
process rendering the same samples, and the merge's time against the render's; the
tiled filter in B bands (one process, then as Ray tasks) against the whole filter of the
same capture (docs/render-farm.md). Run from the repository root:

    python3 crates/python/examples/farm_benchmark.py --size 256 --spp 64 --workers 2 --bands 8
"""

import argparse
import tempfile
import time
from pathlib import Path

import ray

import piaf
import piaf.farm


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--scene", default="cornell")
    p.add_argument("--size", type=int, default=256)
    p.add_argument("--spp", type=int, default=64)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--bands", type=int, default=8)
    a = p.parse_args()
    size = dict(width=a.size, height=a.size)
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        t = time.perf_counter()
        piaf.render(a.scene, d / "one.capture", spp=a.spp, seed=1, **size)
        one = time.perf_counter() - t

        shares = piaf.farm.split_spp(a.spp, a.workers)
        parts, render_s = [], []
        for seed, n in enumerate(shares, 1):
            t = time.perf_counter()
            parts.append(piaf.render(a.scene, d / f"p{seed}.capture", spp=n, seed=seed, **size).path)
            render_s.append(time.perf_counter() - t)
        t = time.perf_counter()
        piaf.merge(parts, d / "merged.capture")
        merge_s = time.perf_counter() - t

        t = time.perf_counter()
        ray.init(num_cpus=a.workers, include_dashboard=False, log_to_driver=False)
        init_s = time.perf_counter() - t
        t = time.perf_counter()
        farm = piaf.farm.render(a.scene, a.spp, a.workers, d / "farm.capture", **size)
        farm_s = time.perf_counter() - t

        # The tiled filter: the whole filter, then B bands one after the other in this
        # process, then B bands as Ray tasks, each stitched.
        t = time.perf_counter()
        whole = farm.filter()
        whole_s = time.perf_counter() - t
        t = time.perf_counter()
        bands = [farm.filter_band(y0, y1) for y0, y1 in piaf.farm.split_rows(a.size, a.bands)]
        bands_s = time.perf_counter() - t
        t = time.perf_counter()
        stitched = farm.stitch(bands)
        stitch_s = time.perf_counter() - t
        t = time.perf_counter()
        farmed = piaf.farm.filter(farm.path, a.bands)
        farm_filter_s = time.perf_counter() - t
        assert (stitched == whole).all() and (farmed == whole).all()
        ray.shutdown()
        size_mb = (d / "farm.capture").stat().st_size / 1e6

    print(f"{a.scene} {a.size}², {a.spp} spp, {a.workers} workers; capture {size_mb:.1f} MB")
    print(f"one process, all threads:        {one:7.2f} s")
    print(f"farm (Ray started before):       {farm_s:7.2f} s  (+ {init_s:.2f} s ray.init)")
    print(f"one part of {shares[0]} spp, all threads: {render_s[0]:7.2f} s")
    print(f"merge of {a.workers} parts:               {merge_s:7.2f} s")
    print(f"filter, whole image:             {whole_s:7.2f} s")
    print(f"filter, {a.bands} bands in turn:         {bands_s:7.2f} s  ({bands_s / whole_s:.2f} × whole) + stitch {stitch_s:.2f} s")
    print(f"filter, {a.bands} bands on Ray, stitched: {farm_filter_s:7.2f} s  ({farm_filter_s / whole_s:.2f} × whole)")


if __name__ == "__main__":
    main()
