"""Fixtures of the Python module's tests: the repository, the `piaf` binary cargo built
(the command line the module must agree with), and tiny captures rendered once."""

import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest

import piaf

REPO = Path(__file__).resolve().parents[3]


def cargo_target_dir():
    out = subprocess.run(
        ["cargo", "metadata", "--format-version", "1", "--no-deps"],
        cwd=REPO,
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    return Path(json.loads(out)["target_directory"])


@pytest.fixture(scope="session")
def piaf_bin():
    """The command line: $PIAF_BIN, else the debug binary `cargo test` builds (built
    here if it is missing)."""
    if os.environ.get("PIAF_BIN"):
        return Path(os.environ["PIAF_BIN"])
    binary = cargo_target_dir() / "debug" / "piaf"
    if not binary.exists():
        subprocess.run(["cargo", "build", "-q", "-p", "piaf-cli"], cwd=REPO, check=True)
    return binary


@pytest.fixture(scope="session")
def cli(piaf_bin):
    """Runs `piaf ARGS...`; returns the completed process (check=False)."""

    def run(*args, cwd=REPO):
        return subprocess.run(
            [str(piaf_bin), *map(str, args)], cwd=cwd, capture_output=True, text=True
        )

    return run


def cli_error(process):
    """The message of a failed command, as the module's exceptions carry it."""
    # 1: an input, output or resource; 2: a parameter (as clap's usage errors).
    assert process.returncode in (1, 2), process.stderr
    last = process.stderr.strip().splitlines()[-1]
    prefix = "piaf: error: "
    assert last.startswith(prefix), process.stderr
    return last[len(prefix) :]


@pytest.fixture(scope="session")
def scene():
    return str(REPO / "scenes" / "cornell")


@pytest.fixture(scope="session")
def capture_path(tmp_path_factory, scene):
    """A 24 × 20 Cornell box at 8 spp, rendered once for the session."""
    path = tmp_path_factory.mktemp("capture") / "cornell.capture"
    piaf.render(scene, path, spp=8, seed=3, width=24, height=20)
    return path


@pytest.fixture()
def copy_of(tmp_path):
    def copy(path):
        target = tmp_path / Path(path).name
        shutil.copyfile(path, target)
        return target

    return copy
