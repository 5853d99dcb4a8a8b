#!/usr/bin/env python3
"""Renders a piaf scene with Mitsuba 3 (variant scalar_rgb unless `--variant`, `path`
integrator, box pixel filter) under piaf's scene conventions (docs/conventions.md), as an independent check
of piaf's tracer.

    python3 tools/mitsuba_reference.py SCENE.toml OUT.exr --spp 1024 [--width W --height H]

The OBJ files are split by material (Mitsuba takes one BSDF per shape) into a temporary
directory; the MTL mapping is the one piaf uses:
  Kd / map_Kd  -> twosided(diffuse), bitmap sRGB, bilinear, repeat
  Ke           -> area emitter (one-sided, winding normal), reflecting with Kd
  Pm 1, Pr, Ks -> twosided(roughconductor ggx, alpha = Pr^2, material none, Ks)
  illum 5, Ks  -> twosided(conductor, material none, Ks)
  illum 7, Ni  -> dielectric(int_ior Ni, ext_ior 1)
"""
import argparse
import os
import sys
import tempfile
import tomllib


def parse_mtl(path):
    materials, current = {}, None
    with open(path) as f:
        for line in f:
            words = line.split()
            if not words or words[0].startswith("#"):
                continue
            key, rest = words[0], words[1:]
            if key == "newmtl":
                current = materials.setdefault(rest[0], {})
            elif current is not None:
                current[key] = rest
    return materials


def split_obj(obj_path, out_dir):
    """Returns ([(material name, obj file, has vn)], MTL path), one OBJ per `usemtl` group."""
    v, vt, vn = [], [], []
    groups, order, current, mtllibs = {}, [], None, []
    with open(obj_path) as f:
        for line in f:
            words = line.split()
            if not words:
                continue
            k = words[0]
            if k == "v":
                v.append(words[1:4])
            elif k == "vt":
                vt.append(words[1:3])
            elif k == "vn":
                vn.append(words[1:4])
            elif k == "mtllib":
                mtllibs += words[1:]
            elif k == "usemtl":
                current = words[1]
                if current not in groups:
                    groups[current] = []
                    order.append(current)
            elif k == "f":
                if current not in groups:
                    groups[current] = []
                    order.append(current)
                groups[current].append(words[1:])
    out = []
    base = os.path.splitext(os.path.basename(obj_path))[0]
    for gi, name in enumerate(order):
        # Re-index the vertices this group uses.
        lines_v, lines_vt, lines_vn, faces = [], [], [], []
        maps = ({}, {}, {})
        lists = (lines_v, lines_vt, lines_vn)
        sources = (v, vt, vn)
        for face in groups[name]:
            idx = []
            for corner in face:
                parts = (corner.split("/") + ["", ""])[:3]
                new = []
                for a in range(3):
                    if parts[a] == "":
                        new.append("")
                        continue
                    i = int(parts[a])
                    i = i - 1 if i > 0 else len(sources[a]) + i
                    if i not in maps[a]:
                        maps[a][i] = len(lists[a]) + 1
                        lists[a].append(sources[a][i])
                    new.append(str(maps[a][i]))
                # v, v/vt, v//vn or v/vt/vn, as in the input.
                idx.append("/".join(new).rstrip("/"))
            faces.append(idx)
        path = os.path.join(out_dir, f"{base}-{gi}.obj")
        with open(path, "w") as f:
            for x in lines_v:
                f.write("v " + " ".join(x) + "\n")
            for x in lines_vt:
                f.write("vt " + " ".join(x) + "\n")
            for x in lines_vn:
                f.write("vn " + " ".join(x) + "\n")
            for face in faces:
                f.write("f " + " ".join(face) + "\n")
        out.append((name, path, bool(lines_vn)))
    mtl = os.path.join(os.path.dirname(obj_path), mtllibs[0]) if mtllibs else None
    return out, mtl


def floats(words, default):
    return [float(x) for x in words] if words else default


def bsdf_for(m, mtl_dir, mi):
    ks = floats(m.get("Ks"), [0.0, 0.0, 0.0])
    kd = floats(m.get("Kd"), [0.0, 0.0, 0.0])
    illum = int(m.get("illum", ["0"])[0])
    emissive = max(floats(m.get("Ke"), [0.0, 0.0, 0.0])) > 0
    rgb = lambda c: {"type": "rgb", "value": c}
    if not emissive and illum == 7:
        return {"type": "dielectric", "int_ior": float(m.get("Ni", ["1.5"])[0]), "ext_ior": 1.0}
    if not emissive and illum == 5:
        return {"type": "twosided", "bsdf": {"type": "conductor", "material": "none", "specular_reflectance": rgb(ks)}}
    if not emissive and float(m.get("Pm", ["0"])[0]) >= 0.5:
        r = float(m.get("Pr", ["0.5"])[0])
        alpha = min(max(r * r, 1e-3), 1.0)
        return {"type": "twosided", "bsdf": {"type": "roughconductor", "distribution": "ggx", "alpha": alpha,
                                              "material": "none", "specular_reflectance": rgb(ks), "sample_visible": True}}
    if "map_Kd" in m:
        tex = {"type": "bitmap", "filename": os.path.join(mtl_dir, m["map_Kd"][-1]), "filter_type": "bilinear",
               "wrap_mode": "repeat", "raw": False}
        return {"type": "twosided", "bsdf": {"type": "diffuse", "reflectance": tex}}
    return {"type": "twosided", "bsdf": {"type": "diffuse", "reflectance": rgb(kd)}}


def load_scene(mi, scene_path, tmp, spp, seed=0, width=None, height=None, max_depth=None):
    """The piaf scene at `scene_path` as a Mitsuba scene of the current variant; its split
    OBJ files are written to `tmp`, which must outlive the scene."""
    with open(scene_path, "rb") as f:
        scene = tomllib.load(f)
    root = os.path.dirname(os.path.abspath(scene_path))
    cam = scene["camera"]
    width = width or cam["width"]
    height = height or cam["height"]
    max_depth = max_depth or cam.get("max_depth", 16)
    d = {
        "type": "scene",
        # rr_depth 3: piaf starts Russian roulette after 3 bounces (the paper's default).
        "integrator": {"type": "path", "max_depth": max_depth, "rr_depth": 3, "hide_emitters": False},
        "sensor": {
            "type": "perspective",
            "fov_axis": "y",
            "fov": cam["fov_y_deg"],
            "to_world": mi.ScalarTransform4f().look_at(origin=cam["eye"], target=cam["target"], up=cam["up"]),
            "film": {"type": "hdrfilm", "width": width, "height": height, "rfilter": {"type": "box"},
                     "pixel_format": "rgb"},
            "sampler": {"type": "independent", "sample_count": spp, "seed": seed},
        },
    }
    k = 0
    for obj in scene["objs"]:
        parts, mtl = split_obj(os.path.join(root, obj), tmp)
        mats = parse_mtl(mtl) if mtl else {}
        mtl_dir = os.path.dirname(mtl) if mtl else root
        for name, path, has_vn in parts:
            m = mats.get(name, {"Kd": ["0.5", "0.5", "0.5"]})
            # Without vn, piaf shades with the flat winding normal; Mitsuba would
            # otherwise compute smooth vertex normals.
            shape = {"type": "obj", "filename": path, "bsdf": bsdf_for(m, mtl_dir, mi), "face_normals": not has_vn}
            ke = floats(m.get("Ke"), [0.0, 0.0, 0.0])
            if max(ke) > 0:
                shape["emitter"] = {"type": "area", "radiance": {"type": "rgb", "value": ke}}
                # Light normals come from the winding, never from vn.
                shape["face_normals"] = True
            d[f"shape{k}"] = shape
            k += 1
    return mi.load_dict(d)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scene")
    ap.add_argument("out")
    ap.add_argument("--spp", type=int, default=1024)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--width", type=int)
    ap.add_argument("--height", type=int)
    ap.add_argument("--max-depth", type=int)
    ap.add_argument("--variant", default="scalar_rgb")
    args = ap.parse_args()

    import mitsuba as mi
    mi.set_variant(args.variant)
    with tempfile.TemporaryDirectory() as tmp:
        scene = load_scene(mi, args.scene, tmp, args.spp, args.seed, args.width, args.height, args.max_depth)
        img = mi.render(scene)
        mi.Bitmap(img).write(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
