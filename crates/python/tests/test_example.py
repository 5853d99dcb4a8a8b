"""examples/tune_density.py runs on a tiny scene."""

import runpy
import sys
from pathlib import Path

from conftest import REPO


def test_tune_density_runs_tiny(tmp_path, monkeypatch, scene):
    script = Path(__file__).resolve().parents[1] / "examples" / "tune_density.py"
    args = ["--scene", scene, "--size", "12", "--spp", "4", "--reference-spp", "16"]
    args += ["--densities", "1,4", "--sigmas", "3,5", "--out", str(tmp_path)]
    monkeypatch.setattr(sys, "argv", [str(script), *args])
    monkeypatch.chdir(REPO)
    namespace = runpy.run_path(str(script))
    best = namespace["main"](args)
    assert best[0] == "piaf" and best[1] in (3, 5)
    assert (tmp_path / "tune.png").stat().st_size > 1000
    assert len((tmp_path / "sweep.csv").read_text().splitlines()) == 1 + 1 + 4
