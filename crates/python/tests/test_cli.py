"""The module agrees with the command line bit for bit: inspect, filter, reject,
merge and metrics of the same files."""

import json

import numpy as np
import pytest

import piaf


def bits(image):
    return np.ascontiguousarray(image, dtype="<f4").view("<u4")


def test_inspect_equals_the_command_line(capture_path, cli):
    for verify in [False, True]:
        p = cli("inspect", "--json", *(["--verify"] if verify else []), capture_path)
        assert p.returncode == 0, p.stderr
        expected = json.loads(p.stdout)
        cap = piaf.open(capture_path)
        assert cap.inspect(verify=verify) == expected
        assert cap.statistics() == expected["statistics"]
        assert cap.header == expected["header"]
        assert cap.sections == expected["sections"]


@pytest.mark.parametrize(
    "flags, kwargs",
    [
        ([], {}),
        (["--density", "2", "--sigma", "5"], dict(density=2, sigma=5)),
        (["--mixing", "paper", "--mu", "0.25"], dict(mixing="paper", mu=0.25)),
        (["--mixing", "binned"], dict(mixing="binned")),
        (["--mixture-prior", "2"], dict(mixture_prior=2.0)),
        (["--patch-radius", "0"], dict(patch_radius=0)),
        (["--no-rejection"], dict(rejection=False)),
        (["--no-energy-keep", "--density", "1"], dict(energy_keep=False, density=1)),
        (["--method", "cross-bilateral", "--sigma", "7"], dict(method="cross-bilateral", sigma=7)),
        (["--method", "none"], dict(method="none")),
    ],
)
def test_filter_equals_the_command_line(capture_path, cli, tmp_path, flags, kwargs):
    out = tmp_path / "f.exr"
    p = cli("filter", capture_path, "--out", out, *flags)
    assert p.returncode == 0, p.stderr
    cap = piaf.open(capture_path)
    image = cap.filter(**kwargs)
    assert image.shape == (cap.height, cap.width, 3) and image.dtype == np.float32
    assert np.array_equal(bits(image), bits(piaf.read_exr(out)))


def test_a_sweep_from_one_capture_gives_what_each_command_gives(capture_path, cli, tmp_path):
    cap = piaf.open(capture_path)
    images = {d: cap.filter(density=d) for d in [1, 8, 1]}  # the working copy is reused
    out = tmp_path / "f.exr"
    assert cli("filter", capture_path, "--out", out, "--density", "1").returncode == 0
    assert np.array_equal(bits(images[1]), bits(piaf.read_exr(out)))
    # The capture's own arrays never see the working copy's outlier bits.
    assert not cap.outliers.any()


def test_reject_equals_the_command_line(capture_path, cli, tmp_path):
    out = tmp_path / "r.capture"
    p = cli("reject", capture_path, "--density", "3", "--sigma", "7", "--out", out)
    assert p.returncode == 0, p.stderr
    mask = piaf.open(capture_path).reject(density=3, sigma=7)
    assert mask.dtype == np.bool_
    assert mask.any()
    assert np.array_equal(mask, piaf.open(out).outliers)
    assert np.array_equal(piaf.open(capture_path).reject(), piaf.open(capture_path).reject(
        **piaf.REJECTION_DEFAULTS
    ))
    # Without a density both take the capture's default d (its spp clamped to 4..16).
    default = tmp_path / "default.capture"
    assert cli("reject", capture_path, "--out", default).returncode == 0
    assert np.array_equal(piaf.open(capture_path).reject(), piaf.open(default).outliers)
    spp = piaf.open(capture_path).samples_per_pixel
    assert np.array_equal(
        piaf.open(capture_path).reject(), piaf.open(capture_path).reject(density=min(max(spp, 4), 16))
    )


def test_render_and_merge_equal_the_command_line(scene, cli, tmp_path):
    size = dict(width=12, height=10)
    parts = []
    for seed in [1, 2]:
        path = tmp_path / f"s{seed}.capture"
        cap = piaf.render(scene, path, spp=4, seed=seed, **size)
        assert cap.samples_per_pixel == 4 and cap.seed == seed
        assert (tmp_path / f"s{seed}.exr").exists() and (tmp_path / f"s{seed}.png").exists()
        cli_path = tmp_path / f"cli{seed}.capture"
        p = cli("render", scene, "--spp", 4, "--seed", seed, "--width", 12, "--height", 10, "--out", cli_path)
        assert p.returncode == 0, p.stderr
        assert_same_sections(cap, piaf.open(cli_path))
        parts.append(path)
    merged = piaf.merge(parts, tmp_path / "m.capture")
    p = cli("merge", *parts, "--out", tmp_path / "cli-m.capture")
    assert p.returncode == 0, p.stderr
    assert_same_sections(merged, piaf.open(tmp_path / "cli-m.capture"))
    assert merged.samples_per_pixel == 8


def assert_same_sections(a, b):
    """Sections, not files: the headers' timings differ (formats/capture.md)."""
    assert [(s["tag"], s["crc32"], s["length"]) for s in a.sections] == [
        (s["tag"], s["crc32"], s["length"]) for s in b.sections
    ]
    for name in ["clusters", "cluster_index", "radiance", "texture", "sums"]:
        assert getattr(a, name).tobytes() == getattr(b, name).tobytes(), name


def test_metrics_equal_the_command_line(capture_path, cli, tmp_path):
    cap = piaf.open(capture_path)
    test, reference = tmp_path / "t.exr", tmp_path / "r.exr"
    piaf.write_exr(test, cap.filter())
    piaf.write_exr(reference, cap.radiance)
    p = cli("metrics", "--json", test, reference)
    assert p.returncode == 0, p.stderr
    expected = json.loads(p.stdout)
    assert piaf.metrics(test, reference) == expected
    from_arrays = piaf.metrics(cap.filter(), cap.radiance)
    assert from_arrays["metrics"] == expected["metrics"]


def test_exr_round_trip(tmp_path):
    image = np.random.default_rng(1).random((5, 7, 3), dtype=np.float32)
    piaf.write_exr(tmp_path / "a.exr", image)
    assert np.array_equal(piaf.read_exr(tmp_path / "a.exr"), image)
    piaf.write_exr(tmp_path / "b.exr", image.astype(np.float64)[:, ::-1])  # converted
    assert np.array_equal(piaf.read_exr(tmp_path / "b.exr"), image[:, ::-1])


def test_archive_and_unarchive_equal_the_command_line(capture_path, cli, tmp_path):
    info = piaf.archive(capture_path, tmp_path / "py.piafz", precision="f16", keep_sums=True)
    p = cli("archive", capture_path, "--precision", "f16", "--keep-sums", "--out", tmp_path / "cli.piafz")
    assert p.returncode == 0, p.stderr
    assert (tmp_path / "py.piafz").read_bytes() == (tmp_path / "cli.piafz").read_bytes()
    p = cli("inspect", "--json", tmp_path / "cli.piafz")
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["archive"] == info
    assert info["precision"] == "f16" and not info["sums_left_out"]
    assert info["archive_len"] == (tmp_path / "py.piafz").stat().st_size
    # An archive opens as the capture it holds; unarchive writes that capture.
    back = piaf.unarchive(tmp_path / "py.piafz", tmp_path / "back.capture")
    opened = piaf.open(tmp_path / "py.piafz")
    assert back.statistics() == opened.statistics()
    assert np.array_equal(back.clusters, opened.clusters)
    # Capture.inspect() of an archive describes its prelude, as `piaf inspect` does; of
    # a capture, there is none.
    assert opened.inspect()["archive"] == info
    assert back.inspect()["archive"] is None
    with pytest.raises(piaf.ParameterError, match="precision"):
        piaf.archive(capture_path, tmp_path / "x.piafz", precision="f8")
    assert not (tmp_path / "x.piafz").exists()
