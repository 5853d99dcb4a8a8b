#!/usr/bin/env python3
"""Tracer efficiency, piaf against Mitsuba 3, measured in one run: efficiency is
1 / (relMSE × time) at the same spp, relMSE against a converged Mitsuba reference
(`llvm_ad_rgb`, averaged over passes of different seeds), time the tracing alone (piaf's
own "N spp in T s", which includes its clustering; Mitsuba's `mi.render` call). Both use
every core of the machine.

Mitsuba `llvm_ad_rgb` compiles its kernels on the first call: the time reported is a
second, warm call (the first is shown too). `scalar_rgb` needs no warm-up.

    python3 tools/tracer_efficiency.py target/release/piaf [--scenes cornell,spheres,bars,water]
        [--size 256] [--spp 64] [--reference-spp 2048] [--piaf-variant sobol='--sampler sobol'] [--json]

Mitsuba's LLVM variant needs a libLLVM it can drive (Debian 12: `apt-get install
libllvm19`, then `DRJIT_LIBLLVM_PATH` naming its `libLLVM-19.so`): LLVM 14 and 15 stop
with "Cannot select ... fminimum".

relMSE is `mitsuba_check.rel_mse`: ε = 0.01, with the worst 1 % of pixels left out
(`--trim`), so that one caustic firefly does not decide the comparison; the untrimmed
figure is printed as well.
"""
import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, HERE)

from mitsuba_check import load_exr, rel_mse  # noqa: E402
from mitsuba_reference import load_scene  # noqa: E402


def mitsuba_render(mi, variant, scene_path, size, spp, seed, warm):
    """(image, seconds of the timed call, seconds of the first call)."""
    import numpy as np
    mi.set_variant(variant)
    with tempfile.TemporaryDirectory() as tmp:
        scene = load_scene(mi, scene_path, tmp, spp, seed, size, size)
        first = None
        if warm:
            t = time.perf_counter()
            mi.render(scene, seed=seed + 7919)
            first = time.perf_counter() - t
        t = time.perf_counter()
        img = mi.render(scene, seed=seed)
        img = np.array(img, dtype=np.float64)[..., :3]
        return img, time.perf_counter() - t, first


def piaf_render(piaf, scene_path, size, spp, seed, tmp, extra):
    out = os.path.join(tmp, f"piaf-{spp}-{seed}.capture")
    run = subprocess.run([piaf, "render", scene_path, "--spp", str(spp), "--seed", str(seed), "--out", out,
                          "--width", str(size), "--height", str(size)] + extra,
                         check=True, capture_output=True, text=True)
    m = re.search(r"(\d+) spp in ([0-9.]+) s", run.stderr)
    if not m:
        raise SystemExit(f"piaf printed no tracing time:\n{run.stderr}")
    return load_exr(out[:-len(".capture")] + ".exr"), float(m.group(2))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("piaf")
    ap.add_argument("--scenes", default="cornell,spheres,bars,water")
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--spp", type=int, default=64)
    ap.add_argument("--reference-spp", type=int, default=2048)
    ap.add_argument("--reference-pass", type=int, default=256, help="spp per reference pass")
    ap.add_argument("--trim", type=float, default=0.01)
    ap.add_argument("--piaf-variant", action="append", default=[], metavar="NAME=ARGS",
                    help="also render piaf with these extra arguments, e.g. sobol='--sampler sobol'")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    import mitsuba as mi
    import numpy as np

    results = []
    for name in args.scenes.split(","):
        scene_path = os.path.join(ROOT, "scenes", name, "scene.toml")
        passes = max(1, args.reference_spp // args.reference_pass)
        ref = sum(mitsuba_render(mi, "llvm_ad_rgb", scene_path, args.size, args.reference_pass, 1000 + k, False)[0]
                  for k in range(passes)) / passes
        row = {"scene": name, "size": args.size, "spp": args.spp, "reference_spp": passes * args.reference_pass}
        with tempfile.TemporaryDirectory() as tmp:
            for variant in [""] + args.piaf_variant:
                key, _, extra = variant.partition("=")
                key = "piaf" + (f" {key}" if key else "")
                img, t = piaf_render(args.piaf, scene_path, args.size, args.spp, 1, tmp, extra.split())
                row[key] = {"seconds": t, "rel_mse": rel_mse(img, ref, args.trim),
                            "rel_mse_all": rel_mse(img, ref, 0.0), "mean": float(img.mean())}
        piaf_keys = [k for k in row if k.startswith("piaf")]
        for variant, warm in [("llvm_ad_rgb", True), ("scalar_rgb", False)]:
            img, t, first = mitsuba_render(mi, variant, scene_path, args.size, args.spp, 1, warm)
            row[variant] = {"seconds": t, "first_call_seconds": first, "rel_mse": rel_mse(img, ref, args.trim),
                            "rel_mse_all": rel_mse(img, ref, 0.0), "mean": float(img.mean())}
        for k in piaf_keys + ["llvm_ad_rgb", "scalar_rgb"]:
            row[k]["efficiency"] = 1.0 / (row[k]["rel_mse"] * row[k]["seconds"])
        row["mean_reference"] = float(np.mean(ref))
        for k in piaf_keys:
            row[k]["over_llvm"] = row[k]["efficiency"] / row["llvm_ad_rgb"]["efficiency"]
            row[k]["over_scalar"] = row[k]["efficiency"] / row["scalar_rgb"]["efficiency"]
        results.append(row)
        if not args.json:
            print(f"{name}: {args.size}², {args.spp} spp, reference {row['reference_spp']} spp (llvm_ad_rgb)")
            print(f"  {'':<12} {'seconds':>8} {'relMSE':>10} {'untrimmed':>10} {'mean':>8} {'efficiency':>11}")
            for k in piaf_keys + ["llvm_ad_rgb", "scalar_rgb"]:
                r = row[k]
                print(f"  {k:<12} {r['seconds']:>8.2f} {r['rel_mse']:>10.5f} {r['rel_mse_all']:>10.5f} "
                      f"{r['mean']:>8.4f} {r['efficiency']:>11.1f}")
            for k in piaf_keys:
                print(f"  {k} / llvm_ad_rgb {row[k]['over_llvm']:.2f}x, / scalar_rgb {row[k]['over_scalar']:.2f}x")
            first = row["llvm_ad_rgb"]["first_call_seconds"]
            print(f"  llvm's first call took {first:.2f} s; reference mean {row['mean_reference']:.4f}")
    if args.json:
        print(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
