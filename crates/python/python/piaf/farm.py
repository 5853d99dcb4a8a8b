"""A render farm on Ray: one render split by seed across workers, the partial captures
merged by `piaf merge` as they finish; one filter split into bands of rows, stitched
(docs/render-farm.md).

    python3 -m piaf.farm render SCENE --spp N --workers K --out M.capture [--address ADDR]
    python3 -m piaf.farm filter CAPTURE --bands K --out IMAGE.exr [filter options]

K tasks render seeds 1..K with N/K samples per pixel each (the first N mod K take one
more, so the total is N). With ``--merge tree`` (the default) the parts are merged in a
binary tree fixed by seed order: each merge runs as soon as its two inputs are done, and
the result does not depend on the order the tasks finish in; it is what the same tree of
``piaf merge`` commands writes. ``--merge flat`` waits for every part and merges them in
one step, which is ``piaf merge`` of the K parts. A task whose worker dies is retried by
Ray (``--retries``) without losing the others' work.

``filter`` runs ``Capture.filter_band`` on K bands of rows as tasks, each reading only its
rows of the capture and the rows its windows reach (the capture must be at the same path
on every worker: a shared filesystem, or a local cluster), and ``Capture.stitch`` puts
them together: the image ``piaf filter`` writes with the same options, bit for bit.

Ray is the engine: ``ray.init()`` starts a local cluster of this machine, and the same
code takes ``--address`` for a real one. Everything piaf does happens in the ``piaf``
module on the workers, which must have it installed; this file only splits, schedules
and moves bytes.
"""

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import piaf


def split_spp(spp, workers):
    """Samples per pixel of each of `workers` parts, adding up to `spp`."""
    if workers < 2:
        raise ValueError(f"--workers {workers}: a farm needs at least 2 (use piaf.render)")
    if spp < workers:
        raise ValueError(f"--spp {spp} is fewer than --workers {workers}: every part needs a sample")
    base, extra = divmod(spp, workers)
    return [base + (i < extra) for i in range(workers)]


def portable_scene(scene):
    """The scene as workers should load it: a path made absolute (the workers' working
    directory is not the driver's); a bundled name unchanged, since every piaf holds
    the bundled scenes."""
    given = Path(scene)
    if given.exists():
        return str(given.resolve())
    return scene


def split_rows(height, bands):
    """`bands` bands of rows (first, end) covering 0..height, the first height mod
    bands one row taller."""
    if bands < 1:
        raise ValueError(f"--bands {bands}: give at least 1")
    if bands > height:
        raise ValueError(f"--bands {bands} is more than the image's {height} rows")
    base, extra = divmod(height, bands)
    out, first = [], 0
    for i in range(bands):
        end = first + base + (i < extra)
        out.append((first, end))
        first = end
    return out


def _remote_functions():
    """The tasks and the progress actor, made once Ray is imported (an optional
    dependency: `pip install ray`)."""
    import ray

    @ray.remote(num_cpus=0)
    class Progress:
        """Samples per pixel done by each part, as the workers report them."""

        def __init__(self):
            self.parts = {}

        def started(self, seed, pid):
            # A retried task starts again from zero.
            self.parts[seed] = (pid, 0)

        def report(self, seed, done):
            pid = self.parts.get(seed, (None, 0))[0]
            self.parts[seed] = (pid, done)

        def snapshot(self):
            return dict(self.parts)

    @ray.remote
    def render_part(scene, seed, spp, width, height, tracker):
        tracker.started.remote(seed, os.getpid())
        with tempfile.TemporaryDirectory(prefix="piaf-farm-") as d:
            out = Path(d) / f"seed-{seed}.capture"
            piaf.render(
                scene,
                out,
                spp=spp,
                seed=seed,
                width=width,
                height=height,
                progress=lambda done, _total: tracker.report.remote(seed, done),
            )
            return out.read_bytes()

    @ray.remote
    def merge_parts(*blobs):
        with tempfile.TemporaryDirectory(prefix="piaf-farm-") as d:
            paths = _write_parts(Path(d), blobs)
            out = Path(d) / "merged.capture"
            piaf.merge(paths, out)
            return out.read_bytes()

    return Progress, render_part, merge_parts


def _filter_task():
    import ray

    @ray.remote
    def filter_band(path, first_row, end_row, options):
        return piaf.open(path).filter_band(first_row, end_row, **options)

    return filter_band


def _write_parts(folder, blobs):
    paths = []
    for i, blob in enumerate(blobs):
        path = folder / f"part-{i}.capture"
        path.write_bytes(blob)
        paths.append(path)
    return paths


def merge_plan(leaves, merge_two):
    """The two halves whose merge is the whole: each a leaf, or `merge_two` of the
    plan of its own halves (the tree is fixed by the order of `leaves`)."""

    def node(lo, hi):
        if hi - lo == 1:
            return leaves[lo]
        mid = (lo + hi + 1) // 2
        return merge_two(node(lo, mid), node(mid, hi))

    mid = (len(leaves) + 1) // 2
    return [node(0, mid), node(mid, len(leaves))]


def render(
    scene,
    spp,
    workers,
    out,
    *,
    width=None,
    height=None,
    merge="tree",
    retries=3,
    address=None,
    num_cpus=None,
    progress=None,
):
    """Renders `scene` with `spp` samples per pixel split over `workers` seeds on Ray and
    writes the merged capture `out` (with `piaf.merge`, on this machine); returns it
    opened. `progress(done, total, parts)` is called about twenty times a second with the
    samples per pixel done and asked for across the cluster, and `parts`, seed →
    (worker pid, spp done). Uses the Ray of this process if there is one, else starts
    one (`address`: a cluster's; `num_cpus`: a local one's size) and stops it at the end.
    """
    import ray

    if merge not in ("tree", "flat"):
        raise ValueError(f"merge={merge!r}: expected 'tree' or 'flat'")
    shares = split_spp(spp, workers)
    scene = portable_scene(scene)
    started_here = not ray.is_initialized()
    if started_here:
        ray.init(address=address, num_cpus=num_cpus, log_to_driver=False)
    try:
        Progress, render_part, merge_parts = _remote_functions()
        tracker = Progress.remote()
        parts = [
            render_part.options(max_retries=retries).remote(
                scene, seed, n, width, height, tracker
            )
            for seed, n in enumerate(shares, start=1)
        ]
        if merge == "tree":
            last = merge_plan(
                parts, lambda a, b: merge_parts.options(max_retries=retries).remote(a, b)
            )
        else:
            last = parts
        pending = list(last)
        while pending:
            _, pending = ray.wait(pending, num_returns=len(pending), timeout=0.05)
            if progress is not None:
                snapshot = ray.get(tracker.snapshot.remote())
                done = sum(d for _pid, d in snapshot.values())
                progress(done, spp, snapshot)
        blobs = ray.get(last)
        with tempfile.TemporaryDirectory(prefix="piaf-farm-") as d:
            return piaf.merge(_write_parts(Path(d), blobs), out)
    finally:
        if started_here:
            ray.shutdown()


def filter(
    capture,
    bands,
    out=None,
    *,
    retries=3,
    address=None,
    num_cpus=None,
    verify=False,
    progress=None,
    **options,
):
    """Filters the capture at `capture` in `bands` bands of rows on Ray and stitches
    them; returns the (height, width, 3) float32 image `Capture.filter(**options)`
    gives, and writes it to the EXR `out` when given. Every worker opens the capture at
    the same (absolute) path and reads only its band's rows and halo: where the bins
    of the binned mixing (the default) lie is worked out here once, from every cluster
    (`Capture.bin_scales`), and given to every band. `verify` checks
    every checksum of the capture here first (reading it whole); without it each band
    checks the invariants of the rows it reads. `progress(done, total)` is called as
    bands finish. Ray as in `render`.
    """
    import ray

    path = str(Path(capture).resolve())
    opened = piaf.open(path)
    if verify:
        opened.verify()
    rows = split_rows(opened.height, bands)
    settings = {**piaf.FILTER_DEFAULTS, **options}
    if settings["method"] == "poisson" and settings["mixing"] == "binned" and settings.get("mixture_prior") is None:
        options = {**options, "bin_scales": opened.bin_scales()}
    started_here = not ray.is_initialized()
    if started_here:
        ray.init(address=address, num_cpus=num_cpus, log_to_driver=False)
    try:
        task = _filter_task().options(max_retries=retries)
        pending = [task.remote(path, first, end, options) for first, end in rows]
        done = []
        while pending:
            finished, pending = ray.wait(pending, num_returns=1)
            done.extend(ray.get(finished))
            if progress is not None:
                progress(len(done), len(rows))
        image = opened.stitch(done)
    finally:
        if started_here:
            ray.shutdown()
    if out is not None:
        piaf.write_exr(out, image)
    return image


def _filter_options(a):
    options = dict(method=a.method, sigma=a.sigma, mu=a.mu, mixing=a.mixing, patch_radius=a.patch_radius)
    for name in ("density", "mixture_prior"):
        if getattr(a, name) is not None:
            options[name] = getattr(a, name)
    if a.no_rejection:
        options["rejection"] = False
    if a.no_energy_keep:
        options["energy_keep"] = False
    return options


def _bar(done, total, parts, started):
    width = 30
    filled = width * done // max(total, 1)
    rate = done / max(time.monotonic() - started, 1e-9)
    sys.stderr.write(
        f"\r[{'#' * filled}{'.' * (width - filled)}] {done}/{total} spp, "
        f"{len(parts)} parts started, {rate:.1f} spp/s"
    )
    sys.stderr.flush()


def main(argv=None):
    p = argparse.ArgumentParser(prog="python3 -m piaf.farm", description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("render", help="render one image split by seed across Ray workers")
    r.add_argument("scene", help="a bundled scene name, a scene.toml or its folder")
    r.add_argument("--spp", type=int, required=True, help="samples per pixel in all")
    r.add_argument("--workers", type=int, required=True, help="tasks (seeds 1..K)")
    r.add_argument("--out", type=Path, required=True, help="the merged capture")
    r.add_argument("--width", type=int)
    r.add_argument("--height", type=int)
    r.add_argument("--merge", choices=["tree", "flat"], default="tree")
    r.add_argument("--retries", type=int, default=3, help="Ray's retries of a task whose worker died")
    r.add_argument("--address", help="a Ray cluster to join (default: a local one)")
    r.add_argument("--num-cpus", type=int, help="CPUs of the local cluster (default: all)")
    f = sub.add_parser("filter", help="filter one capture in bands of rows across Ray workers")
    f.add_argument("capture", type=Path, help="the capture (at the same path on every worker)")
    f.add_argument("--bands", type=int, required=True, help="bands of rows, one task each")
    f.add_argument("--out", type=Path, required=True, help="the stitched image (EXR)")
    defaults = piaf.FILTER_DEFAULTS
    f.add_argument("--method", default=defaults["method"], choices=[m for m in piaf.METHODS if m != "oidn"])
    f.add_argument("--density", type=int, help="noise removal's density threshold d")
    f.add_argument("--sigma", type=int, default=defaults["sigma"])
    f.add_argument("--mu", type=float, default=defaults["mu"])
    f.add_argument("--mixing", default=defaults["mixing"], choices=piaf.MIXINGS)
    f.add_argument("--mixture-prior", type=float, dest="mixture_prior")
    f.add_argument("--patch-radius", type=int, default=defaults["patch_radius"], dest="patch_radius")
    f.add_argument("--no-rejection", action="store_true")
    f.add_argument("--no-energy-keep", action="store_true")
    f.add_argument("--verify", action="store_true", help="check every checksum of the capture first")
    f.add_argument("--retries", type=int, default=3, help="Ray's retries of a task whose worker died")
    f.add_argument("--address", help="a Ray cluster to join (default: a local one)")
    f.add_argument("--num-cpus", type=int, help="CPUs of the local cluster (default: all)")
    a = p.parse_args(argv)
    started = time.monotonic()
    if a.command == "filter":
        return _main_filter(a, started)
    show = (lambda *x: _bar(*x, started)) if sys.stderr.isatty() else None
    try:
        capture = render(
            a.scene,
            a.spp,
            a.workers,
            a.out,
            width=a.width,
            height=a.height,
            merge=a.merge,
            retries=a.retries,
            address=a.address,
            num_cpus=a.num_cpus,
            progress=show,
        )
    except (piaf.Error, ValueError) as e:
        print(f"\npiaf.farm: error: {e}", file=sys.stderr)
        return 1
    print(
        f"\npiaf.farm: {a.workers} parts, {capture.samples_per_pixel} spp "
        f"(seeds {capture.metadata.get('merged seeds')}), "
        f"{time.monotonic() - started:.1f} s; wrote {a.out}",
        file=sys.stderr,
    )
    return 0


def _main_filter(a, started):
    def show(done, total):
        if sys.stderr.isatty():
            sys.stderr.write(f"\r{done}/{total} bands filtered")
            sys.stderr.flush()

    try:
        image = filter(
            a.capture,
            a.bands,
            a.out,
            retries=a.retries,
            address=a.address,
            num_cpus=a.num_cpus,
            verify=a.verify,
            progress=show,
            **_filter_options(a),
        )
    except (piaf.Error, ValueError) as e:
        print(f"\npiaf.farm: error: {e}", file=sys.stderr)
        return 1
    height, width, _ = image.shape
    print(
        f"\npiaf.farm: {a.bands} bands of {width} × {height}, "
        f"{time.monotonic() - started:.1f} s; wrote {a.out}",
        file=sys.stderr,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
