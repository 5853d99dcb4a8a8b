"""The GIL is released while the library works: another Python thread runs meanwhile."""

import threading
import time

import piaf


def test_filter_releases_the_gil(tmp_path, scene):
    cap = piaf.render(scene, tmp_path / "c.capture", spp=8, width=64, height=64)
    cap.filter(sigma=21)  # the working copy is made outside the measured call
    span = {}

    def work():
        span["start"] = time.perf_counter()
        for _ in range(3):
            cap.filter(sigma=21)
        span["end"] = time.perf_counter()

    ticks = []
    t = threading.Thread(target=work)
    t.start()
    while t.is_alive():
        ticks.append(time.perf_counter())
        time.sleep(0.0005)
    t.join()
    start, end = span["start"], span["end"]
    middle = [x for x in ticks if start + (end - start) / 3 < x < end - (end - start) / 3]
    # Held, the GIL would stop this thread for the whole native call.
    assert len(middle) >= 3, (end - start, len(ticks))
