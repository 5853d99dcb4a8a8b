"""The Ray farm on a local Ray of 2 CPUs: its capture is what `piaf merge` makes of the
same seeds, bit for bit, whatever order the tasks finish in and when a worker is killed
mid-render."""

import os
import signal

import numpy as np
import pytest

import piaf
from conftest import REPO

ray = pytest.importorskip("ray")
farm = pytest.importorskip("piaf.farm")


@pytest.fixture(scope="module")
def local_ray():
    ray.init(
        num_cpus=2,
        include_dashboard=False,
        log_to_driver=False,
        object_store_memory=100 * 1024 * 1024,
    )
    yield
    ray.shutdown()


def sections(capture):
    """What must be equal: every section (the headers' timings differ)."""
    return [(s["tag"], s["crc32"], s["length"]) for s in capture.sections], [
        getattr(capture, a).tobytes()
        for a in ["cluster_index", "clusters", "radiance", "texture", "sums", "sample_count"]
    ]


def test_the_split_adds_up():
    assert farm.split_spp(10, 4) == [3, 3, 2, 2]
    assert farm.split_spp(8, 2) == [4, 4]
    with pytest.raises(ValueError):
        farm.split_spp(3, 4)
    with pytest.raises(ValueError):
        farm.split_spp(8, 1)
    tree = farm.merge_plan([1, 2, 3, 4, 5], lambda a, b: (a, b))
    assert tree == [((1, 2), 3), (4, 5)]


def parts_by_cli(cli, scene, tmp_path, shares, width, height):
    paths = []
    for seed, spp in enumerate(shares, start=1):
        path = tmp_path / f"cli-{seed}.capture"
        p = cli("render", scene, "--spp", spp, "--seed", seed, "--width", width, "--height", height, "--out", path)
        assert p.returncode == 0, p.stderr
        paths.append(path)
    return paths


def cli_merge(cli, paths, out):
    p = cli("merge", *paths, "--out", out)
    assert p.returncode == 0, p.stderr
    return out


@pytest.mark.parametrize("merge", ["tree", "flat"])
def test_the_farm_equals_piaf_merge_of_the_same_seeds(local_ray, cli, scene, tmp_path, merge):
    size = dict(width=16, height=12)
    shares = farm.split_spp(10, 4)
    farmed = farm.render(scene, 10, 4, tmp_path / "farm.capture", merge=merge, **size)
    assert farmed.samples_per_pixel == 10
    assert farmed.metadata["merged seeds"] == "1, 2, 3, 4"
    s = parts_by_cli(cli, scene, tmp_path, shares, 16, 12)
    if merge == "flat":
        expected = cli_merge(cli, s, tmp_path / "m.capture")
    else:  # the farm's fixed tree: ((1, 2), (3, 4))
        left = cli_merge(cli, s[:2], tmp_path / "m12.capture")
        right = cli_merge(cli, s[2:], tmp_path / "m34.capture")
        expected = cli_merge(cli, [left, right], tmp_path / "m.capture")
    assert sections(farmed) == sections(piaf.open(expected))


def test_a_killed_worker_is_retried_and_the_result_is_the_same(local_ray, scene, tmp_path):
    # Big enough that a part takes several passes, so the kill lands mid-render.
    size = dict(width=128, height=128)
    killed = []

    def kill_seed_2_once(done, total, parts):
        pid, spp_done = parts.get(2, (None, 0))
        if not killed and pid and 0 < spp_done < 48:
            os.kill(pid, signal.SIGKILL)
            killed.append((pid, spp_done))

    farmed = farm.render(scene, 128, 2, tmp_path / "farm.capture", progress=kill_seed_2_once, **size)
    assert killed, "the render finished before the worker could be killed"
    a = piaf.render(scene, tmp_path / "a.capture", spp=64, seed=1, **size)
    b = piaf.render(scene, tmp_path / "b.capture", spp=64, seed=2, **size)
    expected = piaf.merge([a.path, b.path], tmp_path / "m.capture")
    assert sections(farmed) == sections(expected)


def test_the_command_line(local_ray, scene, tmp_path, monkeypatch):
    monkeypatch.chdir(REPO)
    out = tmp_path / "m.capture"
    assert farm.main(["render", "cornell", "--spp", "4", "--workers", "2", "--width", "8", "--height", "8", "--out", str(out)]) == 0
    assert piaf.open(out).samples_per_pixel == 4
    assert farm.main(["render", "cornell", "--spp", "1", "--workers", "2", "--out", str(out)]) == 1


def bits(image):
    return np.ascontiguousarray(image, dtype=np.float32).view(np.uint32)


def test_the_rows_split_adds_up():
    assert farm.split_rows(10, 3) == [(0, 4), (4, 7), (7, 10)]
    assert farm.split_rows(5, 1) == [(0, 5)]
    for bad in (0, 6):
        with pytest.raises(ValueError):
            farm.split_rows(5, bad)


@pytest.mark.parametrize(
    "options",
    [{}, dict(density=16, sigma=7), dict(mixing="paper", energy_keep=False), dict(method="cross-bilateral"), dict(rejection=False)],
)
def test_bands_stitched_in_any_order_equal_the_whole_filter(capture_path, options):
    cap = piaf.open(capture_path)
    whole = cap.filter(**options)
    bands = [cap.filter_band(a, b, **options) for a, b in [(7, 20), (0, 1), (1, 7)]]
    first_row, image, rejected, source = bands[0]
    assert first_row == 7 and image.shape == (13, 24, 3)
    assert (rejected is not None) == (options.get("energy_keep", True) and "method" not in options and options.get("rejection", True))
    if rejected is not None:
        assert [r.shape for r in rejected] == [(13, 24, 3)] * cap.n_layers
    assert np.array_equal(bits(cap.stitch(bands)), bits(whole))


def test_bands_given_the_bin_scales_once_equal_the_whole_filter(capture_path):
    # What the farm's driver does: the binned mixing's bins worked out once, given to
    # every band, which then reads only its rows.
    cap = piaf.open(capture_path)
    scales = cap.bin_scales()
    assert len(scales) == cap.n_layers and all(np.isfinite(scales))
    bands = [cap.filter_band(a, b, bin_scales=scales) for a, b in [(0, 9), (9, 20)]]
    assert bands[0][3] == cap.filter_band(0, 9)[3]
    assert np.array_equal(bits(cap.stitch(bands)), bits(cap.filter()))
    shifted = [s + 1.0 for s in scales]
    with pytest.raises(piaf.InputError):
        cap.stitch([bands[0], cap.filter_band(9, 20, bin_scales=shifted)])
    with pytest.raises(piaf.ParameterError, match="finite"):
        cap.filter_band(0, 9, bin_scales=[float("nan")] * cap.n_layers)
    with pytest.raises(piaf.ParameterError, match="bin scales for"):
        cap.filter_band(0, 9, bin_scales=scales[:-1])


def test_bands_that_do_not_tile_or_cannot_be_are_refused(capture_path):
    cap = piaf.open(capture_path)
    with pytest.raises(piaf.ParameterError, match="not a band"):
        cap.filter_band(5, 5)
    with pytest.raises(piaf.Error):
        cap.filter_band(0, 5, method="oidn")
    bands = [cap.filter_band(0, 10), cap.filter_band(10, 20, sigma=5)]
    with pytest.raises(piaf.InputError, match="different"):
        cap.stitch(bands)
    with pytest.raises(piaf.InputError, match="missing"):
        cap.stitch(bands[:1])


def test_the_farm_filter_equals_piaf_filter(local_ray, cli, capture_path, tmp_path):
    image = farm.filter(capture_path, 3, tmp_path / "farm.exr", density=8)
    p = cli("filter", capture_path, "--density", 8, "--out", tmp_path / "cli.exr")
    assert p.returncode == 0, p.stderr
    expected = bits(piaf.read_exr(tmp_path / "cli.exr"))
    assert np.array_equal(bits(image), expected)
    assert np.array_equal(bits(piaf.read_exr(tmp_path / "farm.exr")), expected)
    # The command line, with the bands as many as the rows.
    out = tmp_path / "main.exr"
    args = ["filter", str(capture_path), "--bands", "20", "--density", "8", "--out", str(out)]
    assert farm.main(args) == 0
    assert np.array_equal(bits(piaf.read_exr(out)), expected)
    assert farm.main(["filter", str(capture_path), "--bands", "21", "--out", str(out)]) == 1
