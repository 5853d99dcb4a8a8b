#!/usr/bin/env python3
"""Checks piaf's tracer against Mitsuba 3 on a scene: renders a high-spp Mitsuba
reference, then piaf and Mitsuba at increasing spp, and reports relMSE (ε = 0.01,
mean over pixels and channels of (x − r)² / (r² + ε)) of each against the reference.

The worst 1 % of pixels (`--trim`) are left out of relMSE: caustic fireflies. A correct tracer's relMSE falls as 1/spp with no floor, and stays close to Mitsuba's own
at the same spp. Exits 1 if piaf's error at the highest spp exceeds `--tolerance` times
Mitsuba's (a bias floor shows there), or if it falls by less than an eighth of the
ideal 1/spp factor over the spp range.

    python3 tools/mitsuba_check.py PIAF_BINARY scenes/cornell/scene.toml [--size 24]
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))


def rel_mse(x, r, trim):
    """relMSE over pixels, leaving out the `trim` share of pixels with the largest error:
    the rare bright caustic paths (fireflies) of either image or of the reference would
    otherwise decide the comparison by luck."""
    import numpy as np
    per_pixel = np.mean((x - r) ** 2 / (r * r + 0.01), axis=-1).ravel()
    keep = int(round(len(per_pixel) * (1.0 - trim)))
    return float(np.mean(np.sort(per_pixel)[:keep]))


def load_exr(path):
    import mitsuba as mi
    import numpy as np
    return np.array(mi.Bitmap(path), dtype=np.float64)[..., :3]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("piaf")
    ap.add_argument("scene")
    ap.add_argument("--size", type=int, default=24)
    ap.add_argument("--reference-spp", type=int, default=8192)
    ap.add_argument("--spp", default="4,16,64,256")
    ap.add_argument("--tolerance", type=float, default=1.5)
    ap.add_argument("--trim", type=float, default=0.01, help="share of worst pixels left out (default 0.01)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    import mitsuba as mi
    mi.set_variant("scalar_rgb")
    spps = [int(s) for s in args.spp.split(",")]
    size = ["--width", str(args.size), "--height", str(args.size)]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        ref_path = os.path.join(tmp, "ref.exr")
        subprocess.run([sys.executable, os.path.join(HERE, "mitsuba_reference.py"), args.scene, ref_path,
                        "--spp", str(args.reference_spp), "--seed", "1000"] + size, check=True)
        ref = load_exr(ref_path)
        for spp in spps:
            mi_path = os.path.join(tmp, f"mi{spp}.exr")
            subprocess.run([sys.executable, os.path.join(HERE, "mitsuba_reference.py"), args.scene, mi_path,
                            "--spp", str(spp), "--seed", str(spp)] + size, check=True)
            cap = os.path.join(tmp, f"piaf{spp}.capture")
            subprocess.run([args.piaf, "render", args.scene, "--spp", str(spp), "--seed", str(spp), "--out", cap] + size,
                           check=True, stderr=subprocess.DEVNULL)
            ours, theirs = load_exr(cap[:-len(".capture")] + ".exr"), load_exr(mi_path)
            rows.append({"spp": spp, "piaf": rel_mse(ours, ref, args.trim), "mitsuba": rel_mse(theirs, ref, args.trim),
                         "mean_piaf": float(ours.mean()), "mean_mitsuba": float(theirs.mean()),
                         "mean_reference": float(ref.mean())})
    first, last = rows[0], rows[-1]
    ideal = last["spp"] / first["spp"]
    fall = first["piaf"] / max(last["piaf"], 1e-30)
    # Mitsuba's own fall over the same range is what "noise level" looks like here: the
    # reference's noise and fireflies set a floor for both renderers alike.
    mitsuba_fall = first["mitsuba"] / max(last["mitsuba"], 1e-30)
    ratio = last["piaf"] / max(last["mitsuba"], 1e-30)
    # A bias shows as a floor: piaf's error stops falling while Mitsuba's goes on, so the
    # ratio at the highest spp grows. Fireflies make any single point lucky or unlucky,
    # so the fall itself is only required to be clearly more than none.
    ok = ratio <= args.tolerance and fall >= ideal / 8
    result = {"scene": args.scene, "size": args.size, "reference_spp": args.reference_spp, "rows": rows,
              "fall": fall, "mitsuba_fall": mitsuba_fall, "ideal_fall": ideal, "ratio_at_highest_spp": ratio, "ok": ok}
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(f"{args.scene}: {args.size}x{args.size}, Mitsuba reference {args.reference_spp} spp")
        print(f"{'spp':>6} {'relMSE piaf':>14} {'relMSE mitsuba':>15} {'mean piaf':>10} {'mean mitsuba':>13}")
        for r in rows:
            print(f"{r['spp']:>6} {r['piaf']:>14.6f} {r['mitsuba']:>15.6f} {r['mean_piaf']:>10.5f} {r['mean_mitsuba']:>13.5f}")
        print(f"over {ideal:.0f}x the samples piaf's relMSE falls {fall:.1f}x (Mitsuba's {mitsuba_fall:.1f}x); "
              f"at {last['spp']} spp it is {ratio:.2f}x Mitsuba's: {'ok' if ok else 'FAILED'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
