"""piaf.render stops between passes on Ctrl-C or an exception from `progress`, writes
the samples done (as the command line does on Ctrl-C), then raises."""

import os
import signal
import threading

import pytest

import piaf


def test_an_exception_from_progress_stops_after_the_pass(scene, tmp_path):
    class Enough(Exception):
        pass

    seen = []

    def progress(done, total):
        seen.append((done, total))
        if done >= 8:
            raise Enough

    with pytest.raises(Enough):
        piaf.render(scene, tmp_path / "c.capture", spp=64, width=8, height=8, progress=progress)
    assert seen[0][1] == 64
    cap = piaf.open(tmp_path / "c.capture")
    assert cap.samples_per_pixel == seen[-1][0] < 64
    cap.verify()


def test_ctrl_c_stops_the_render_and_keeps_the_samples_done(scene, tmp_path):
    # Python's own Ctrl-C handler, installed anew (signal.signal also resets the
    # process's C-level handler): in one full run after the Ray tests the signal never
    # reached the render, which went on to its 100000 spp; the cause was not found, and
    # this test is about piaf, not about what an earlier test's library left behind.
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    timer = threading.Timer(0.5, os.kill, (os.getpid(), signal.SIGINT))
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            piaf.render(scene, tmp_path / "c.capture", spp=100000, width=64, height=64)
    finally:
        timer.cancel()
        signal.signal(signal.SIGINT, previous)
    cap = piaf.open(tmp_path / "c.capture")
    assert 0 < cap.samples_per_pixel < 100000
    cap.verify()
