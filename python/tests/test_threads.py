"""The GIL is released during long calls, and Ctrl-C stops them quickly."""

import faulthandler
import os
import subprocess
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
    """SIGINT to the process after `seconds`, as a terminal's Ctrl-C sends it (from a
    child process, so that nothing in this interpreter has to run for it to arrive)."""
    return subprocess.Popen(
        ["sh", "-c", f"sleep {seconds}; date +%s.%N; kill -INT {os.getpid()}"],
        stdout=subprocess.PIPE,
        text=True,
    )


def latency(killer):
    """Seconds from the signal's sending (the child prints the time just before) to now."""
    now = time.time()
    sent = float(killer.communicate()[0])
    return now - sent


@pytest.fixture
def watchdog():
    """A call that ignored the signal would run for minutes: dump the stacks and end
    the session after 60 s instead of hanging CI."""
    faulthandler.dump_traceback_later(60, exit=True)
    yield
    faulthandler.cancel_dump_traceback_later()


@pytest.mark.skipif(os.name != "posix", reason="POSIX signals")
def test_ctrl_c_stops_montecarlo_quickly(watchdog):
    sc = formation.Scenario.load(SCENARIOS / "paper-uncertain.ron")
    killer = interrupt_after(0.3)
    t0 = time.perf_counter()
    with pytest.raises(KeyboardInterrupt):
        formation.montecarlo(sc, runs=100_000, threads=2)
    assert latency(killer) < 0.5
    assert time.perf_counter() - t0 < 30
    # the flag is cleared: the next calls run to the end
    assert len(formation.montecarlo(sc, runs=2)["run"]) == 2
    assert formation.Scenario.paper().run().completed


@pytest.mark.skipif(os.name != "posix", reason="POSIX signals")
def test_ctrl_c_stops_a_long_run_quickly(watchdog):
    text = (SCENARIOS / "paper.ron").read_text().replace("duration: 30.0,", "duration: 100000.0,")
    sc = formation.Scenario.from_str(text, "long")
    killer = interrupt_after(0.3)
    t0 = time.perf_counter()
    with pytest.raises(KeyboardInterrupt):
        sc.run()
    assert latency(killer) < 0.5
    assert time.perf_counter() - t0 < 30
    assert formation.Scenario.paper().run().completed
