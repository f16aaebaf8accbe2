"""The GIL is released during long calls, and Ctrl-C stops them quickly."""

import os
import signal
import threading
import time

import pytest

import formation
from conftest import SCENARIOS


class Counter(threading.Thread):
    def __init__(self):
        super().__init__(daemon=True)
        self.count = 0
        self.stop = False

    def run(self):
        while not self.stop:
            self.count += 1


def test_a_second_thread_progresses_during_montecarlo():
    sc = formation.Scenario.load(SCENARIOS / "paper-uncertain.ron")
    c = Counter()
    c.start()
    time.sleep(0.05)
    before = c.count
    t0 = time.perf_counter()
    cols = formation.montecarlo(sc, runs=8, seed=1, threads=1)
    elapsed = time.perf_counter() - t0
    after = c.count
    c.stop = True
    c.join()
    assert len(cols["run"]) == 8
    # a call holding the GIL would leave the counter where it was (at most a switch
    # interval's worth); released, it counts all along
    assert elapsed > 0.05, elapsed
    assert after - before > 10_000, (after - before, elapsed)


def test_a_second_thread_progresses_during_run():
    sc = formation.Scenario.load(SCENARIOS / "chain5_circle.ron")
    c = Counter()
    c.start()
    time.sleep(0.05)
    before = c.count
    sc.run()
    after = c.count
    c.stop = True
    c.join()
    assert after - before > 10_000


def interrupt_after(seconds):
    main = threading.main_thread().ident

    def fire():
        time.sleep(seconds)
        signal.pthread_kill(main, signal.SIGINT)

    threading.Thread(target=fire, daemon=True).start()


@pytest.mark.skipif(not hasattr(signal, "pthread_kill"), reason="POSIX signals")
def test_ctrl_c_stops_montecarlo_quickly():
    sc = formation.Scenario.load(SCENARIOS / "paper-uncertain.ron")
    interrupt_after(0.3)
    t0 = time.perf_counter()
    with pytest.raises(KeyboardInterrupt):
        formation.montecarlo(sc, runs=100_000, threads=2)
    elapsed = time.perf_counter() - t0
    assert elapsed < 0.3 + 0.5, elapsed
    # the flag is cleared: the next calls run to the end
    assert len(formation.montecarlo(sc, runs=2)["run"]) == 2
    assert formation.Scenario.paper().run().completed


@pytest.mark.skipif(not hasattr(signal, "pthread_kill"), reason="POSIX signals")
def test_ctrl_c_stops_a_long_run_quickly():
    text = (SCENARIOS / "paper.ron").read_text().replace("duration: 30.0,", "duration: 100000.0,")
    sc = formation.Scenario.from_str(text, "long")
    interrupt_after(0.3)
    t0 = time.perf_counter()
    with pytest.raises(KeyboardInterrupt):
        sc.run()
    assert time.perf_counter() - t0 < 0.3 + 0.5
    assert formation.Scenario.paper().run().completed
