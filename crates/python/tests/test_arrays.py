"""Sections as numpy arrays: the spec's dtype, no copies, read-only, alive as long as
an array refers to the mapping."""

import gc

import numpy as np
import pytest

import piaf

SECTIONS = {
    "CLINDEX": "cluster_index",
    "CLUSTERS": "clusters",
    "DEPTH": "depth",
    "NORMAL": "normal",
    "TEXTURE": "texture",
    "EMISSION": "emission",
    "RADIANCE": "radiance",
    "SPP": "sample_count",
    "SUMS": "sums",
}


def test_the_cluster_dtype_is_the_spec_table():
    dt = piaf.CLUSTER_DTYPE
    assert dt.itemsize == 36
    assert [(name, dt.fields[name][1]) for name in dt.names] == [
        ("radiance", 0),
        ("irradiance", 12),
        ("min", 24),
        ("max", 28),
        ("count_and_flag", 32),
    ]
    assert dt["radiance"] == np.dtype(("<f4", (3,)))
    assert dt["count_and_flag"] == np.dtype("<u4")


@pytest.mark.parametrize("in_memory", [False, True])
def test_every_section_is_a_view_of_the_file_without_a_copy(capture_path, in_memory):
    cap = piaf.open(capture_path, in_memory=in_memory)
    assert cap.in_memory == in_memory
    offsets = {s["tag"]: s for s in cap.sections}
    assert set(offsets) == set(SECTIONS)
    for tag, attribute in SECTIONS.items():
        array = getattr(cap, attribute)
        data = array.__array_interface__["data"][0]
        assert data == cap.address + offsets[tag]["offset"], tag
        assert array.nbytes == offsets[tag]["length"], tag
        assert not array.flags.writeable, tag
        assert not array.flags.owndata, tag
    # The file's bytes, read independently, are what the arrays show.
    raw = capture_path.read_bytes()
    s = offsets["RADIANCE"]
    expected = np.frombuffer(raw, "<f4", s["element_count"] * 3, s["offset"])
    assert np.array_equal(cap.radiance.ravel(), expected)
    assert cap.radiance.shape == (cap.height, cap.width, 3)
    assert cap.texture.shape == (cap.n_layers, cap.height, cap.width, 3)
    assert cap.sums.shape == (cap.height, cap.width, 13 + 4 * cap.n_layers)


def test_writing_to_an_array_raises(capture_path):
    cap = piaf.open(capture_path)
    for attribute in ["radiance", "clusters", "depth", "cluster_index"]:
        array = getattr(cap, attribute)
        with pytest.raises(ValueError, match="read-only"):
            array[0] = 0
        with pytest.raises(ValueError, match="WRITEABLE"):
            array.setflags(write=True)
    with pytest.raises(ValueError):
        cap.clusters["count_and_flag"][0] = 1
    np.copyto(np.empty_like(cap.radiance), cap.radiance)  # reading is fine


def test_an_array_keeps_the_mapping_alive(capture_path):
    cap = piaf.open(capture_path)
    radiance, clusters = cap.radiance, cap.clusters
    copy = radiance.copy()
    del cap
    gc.collect()
    assert np.array_equal(radiance, copy)
    assert clusters["count_and_flag"].min() >= 1


def test_the_clusters_hold_the_spec_invariants(capture_path):
    cap = piaf.open(capture_path)
    index, clusters = cap.cluster_index, cap.clusters
    assert index[0] == 0 and index[-1] == len(clusters)
    counts = (clusters["count_and_flag"] & 0x7FFFFFFF).astype(np.int64)
    cumulative = np.concatenate([[0], np.cumsum(counts)])
    per_pixel_layer = cumulative[index[1:]] - cumulative[index[:-1]]
    expected = np.tile(cap.sample_count.ravel(), cap.n_layers)
    assert np.array_equal(per_pixel_layer, expected)
    assert np.array_equal(cap.outliers, clusters["count_and_flag"] >> 31 == 1)


def test_header_attributes(capture_path):
    cap = piaf.open(capture_path)
    h = cap.header
    assert (cap.width, cap.height, cap.samples_per_pixel, cap.seed) == (24, 20, 8, 3)
    for name in [
        "width",
        "height",
        "max_clusters",
        "samples_per_pixel",
        "batch_size",
        "mu",
        "phi",
        "seed",
        "max_depth",
        "russian_roulette_depth",
        "piaf_version",
        "layers",
        "scene",
        "camera",
        "timings",
        "metadata",
    ]:
        assert getattr(cap, name) == h[name], name
    assert cap.n_layers == len(h["layers"]) == 3
    assert cap.format_version == (1, 1)
    assert cap.file_len == capture_path.stat().st_size
