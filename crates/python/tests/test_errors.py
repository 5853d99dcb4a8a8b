"""Errors: exception classes by kind, the command line's messages, and a damaged
capture that raises instead of crashing."""

import numpy as np
import pytest

import piaf
from conftest import cli_error


def test_classes_follow_the_error_kind():
    assert issubclass(piaf.ParameterError, ValueError)
    assert issubclass(piaf.InputError, OSError)
    assert issubclass(piaf.OutputError, OSError)
    for c in [piaf.ParameterError, piaf.InputError, piaf.OutputError, piaf.UnavailableError]:
        assert issubclass(c, piaf.Error)


@pytest.mark.parametrize(
    "flags, kwargs",
    [
        (["--sigma", "4"], dict(sigma=4)),
        (["--sigma", "129"], dict(sigma=129)),
        (["--mu", "0"], dict(mu=0.0)),
        (["--mixture-prior=-1"], dict(mixture_prior=-1.0)),
    ],
)
def test_a_bad_parameter_is_a_parameter_error_with_the_cli_message(
    capture_path, cli, tmp_path, flags, kwargs
):
    expected = cli_error(cli("filter", capture_path, "--out", tmp_path / "f.exr", *flags))
    with pytest.raises(piaf.ParameterError) as e:
        piaf.open(capture_path).filter(**kwargs)
    assert str(e.value) == expected


def test_unknown_names_are_parameter_errors(capture_path):
    cap = piaf.open(capture_path)
    with pytest.raises(piaf.ParameterError, match='"cross-bilateral"'):
        cap.filter(method="gauss")
    with pytest.raises(ValueError, match='"consistent"'):
        cap.filter(mixing="mean")
    with pytest.raises(piaf.ParameterError):
        cap.reject(sigma=2)


def test_oidn_without_the_feature_is_unavailable(capture_path):
    if piaf.OIDN_AVAILABLE:
        pytest.skip("this build has OIDN")
    with pytest.raises(piaf.UnavailableError, match="oidn"):
        piaf.open(capture_path).filter(method="oidn")


def damaged(copy_of, capture_path, tag):
    """A copy with one byte of section `tag` flipped."""
    path = copy_of(capture_path)
    section = next(s for s in piaf.open(path).sections if s["tag"] == tag)
    raw = bytearray(path.read_bytes())
    raw[section["offset"] + section["length"] // 2] ^= 0x40
    path.write_bytes(bytes(raw))
    return path


@pytest.mark.parametrize("tag", ["CLUSTERS", "CLINDEX", "RADIANCE"])
def test_a_damaged_section_raises_the_cli_message(copy_of, capture_path, cli, tmp_path, tag):
    path = damaged(copy_of, capture_path, tag)
    cap = piaf.open(path)  # opening reads no section
    _ = cap.clusters["radiance"].sum()  # the arrays stay in bounds whatever the bytes
    if tag == "CLINDEX":  # the statistics need a sound index, as `piaf inspect` says
        expected = cli_error(cli("inspect", path))
        with pytest.raises(piaf.InputError) as e:
            cap.statistics()
        assert str(e.value) == expected
    else:
        cap.statistics()
    expected = cli_error(cli("inspect", "--verify", path))
    with pytest.raises(piaf.InputError) as e:
        cap.verify()
    assert str(e.value) == expected
    assert "checksum" in str(e.value) or "CRC" in str(e.value)
    expected = cli_error(cli("filter", path, "--out", tmp_path / "f.exr"))
    with pytest.raises(piaf.InputError) as e:
        cap.filter()
    assert str(e.value) == expected
    with pytest.raises(OSError):
        cap.reject()


@pytest.mark.parametrize("keep", [0, 10, 63, 64, 300, -1])
def test_a_truncated_or_garbage_file_raises_at_open(copy_of, capture_path, cli, keep):
    path = copy_of(capture_path)
    raw = path.read_bytes()
    path.write_bytes(raw[:keep] if keep >= 0 else raw[:-1])
    expected = cli_error(cli("inspect", path))
    for in_memory in [False, True]:
        with pytest.raises(piaf.InputError) as e:
            piaf.open(path, in_memory=in_memory)
        assert str(e.value) == expected


def test_a_replaced_file_is_not_filtered_under_the_old_capture(copy_of, capture_path, scene):
    path = copy_of(capture_path)
    cap = piaf.open(path)
    piaf.render(scene, path, spp=2, width=24, height=20)
    with pytest.raises(piaf.InputError, match="has been replaced"):
        cap.filter()
    assert cap.radiance.shape == (20, 24, 3)  # the old mapping stays readable


def test_outputs_are_checked(capture_path, scene, tmp_path):
    with pytest.raises(piaf.OutputError):
        piaf.write_exr(tmp_path / "missing" / "deeper" / "a.exr", np.zeros((2, 2, 3)))
    with pytest.raises(piaf.ParameterError, match="names the capture"):
        piaf.render(scene, tmp_path / "a.exr", spp=1, width=4, height=4)
    with pytest.raises(piaf.ParameterError, match="also an input"):
        piaf.merge([capture_path, capture_path], capture_path)
    with pytest.raises(ValueError, match="shape"):
        piaf.write_exr(tmp_path / "b.exr", np.zeros((2, 2)))
    with pytest.raises(piaf.InputError):
        piaf.read_exr(tmp_path / "none.exr")


def test_random_damage_raises_a_piaf_error_or_nothing(tmp_path, scene):
    """Bytes flipped anywhere in a tiny capture: every operation either works or raises
    a piaf.Error; none panics (a pyo3 PanicException is no piaf.Error) or crashes."""
    source = tmp_path / "tiny.capture"
    piaf.render(scene, source, spp=4, width=6, height=5)
    raw = source.read_bytes()
    rng = np.random.default_rng(17)
    path = tmp_path / "damaged.capture"
    opened = 0
    for _ in range(150):
        damaged = bytearray(raw)
        for at in rng.integers(0, len(raw), size=rng.integers(1, 4)):
            damaged[at] ^= 1 << int(rng.integers(0, 8))
        path.write_bytes(bytes(damaged))
        try:
            cap = piaf.open(path, in_memory=bool(rng.integers(0, 2)))
        except piaf.InputError:
            continue
        opened += 1
        for array in ["clusters", "cluster_index", "radiance", "texture", "sums", "outliers"]:
            getattr(cap, array)
        for call in [
            cap.statistics,
            cap.inspect,
            cap.verify,
            lambda: cap.filter(sigma=3),
            lambda: cap.reject(sigma=3),
        ]:
            try:
                call()
            except piaf.Error:
                pass
    assert opened > 10  # most flips land in sections, which opening does not read
