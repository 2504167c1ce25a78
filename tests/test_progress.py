"""The search's progress line: counts, and an ETA from the measured time per step (a fake clock
stands in for time), never before a step was measured; the non-terminal display's lines."""
import io

from rich.console import Console

from brace_design.progress import StageClock, eta_words, search_progress


class FakeTime:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def test_wide_search_counts_designs_and_eta_is_the_measured_rate():
    t = FakeTime()
    c = StageClock(clock=t)
    c.tick("rings", 0, 1)
    assert c.text() == "re-fitting the rings at candidate heights (0 s)"
    t.t += 3
    c.tick("screen", 0, 1)
    t.t += 2
    assert c.text() == "screening ring heights x actuators (2 s)"
    c.tick("search", 0, 3)
    assert c.text() == "searching designs 0/3, ETA after the first step"
    t.t += 10                                   # the first design took 10 s
    c.tick("search", 1, 3)
    assert c.eta_s() == 20.0 and c.text() == "searching designs 1/3, ETA 20 s"
    t.t += 4                                    # counts down between ticks
    assert c.text() == "searching designs 1/3, ETA 16 s"
    t.t += 8                                    # second design: 12 s; mean 11 s per design
    c.tick("search", 2, 3)
    assert c.eta_s() == 11.0
    t.t += 30                                   # slower than measured: never a negative ETA
    assert c.text() == "searching designs 2/3, finishing"


def test_fixed_search_counts_generations_not_the_start_announcement():
    t = FakeTime()
    c = StageClock(clock=t)
    c.tick("start", 0, 4)                       # announces 4 generations, counts none
    assert not c.counted() and c.text().startswith("local searches")
    t.t += 5
    c.tick("search", 1, 4)
    assert c.text() == "search generation 1/4, ETA after the first step"
    t.t += 6
    c.tick("search", 2, 4)
    assert c.text() == "search generation 2/4, ETA 12 s"
    c.tick("verify", 0, 1)
    assert c.text() == "verifying on the dense pose set (0 s)"


def test_eta_words():
    assert eta_words(20.4) == "ETA 20 s" and eta_words(125) == "ETA 2 min 5 s"
    assert eta_words(0.2) == "finishing"


def test_log_lines_when_not_a_terminal():
    buf = io.StringIO()
    con = Console(file=buf, force_terminal=False, width=100)
    with search_progress(con, note_every_s=0.0) as tick:
        tick("screen", 0, 1, float("nan"))
        tick("search", 0, 3, float("nan"))
        tick("search", 1, 3, 1.25)
    lines = [x.split("] ", 1)[1] for x in buf.getvalue().splitlines()]
    assert lines[0] == "screening ring heights x actuators"
    assert lines[1] == "searching designs 0/3, ETA after the first step"
    assert lines[2].startswith("searching designs 1/3, ") and lines[2].endswith("objective 1.250")
    buf2 = io.StringIO()
    with search_progress(Console(file=buf2), disable=True) as tick:
        tick("search", 1, 3, 1.0)
    assert buf2.getvalue() == ""


def test_fractional_steps_refine_the_eta():
    """A design part-way through (done 0.5 of 3 after 5 s): 10 s per design, 25 s left; the count
    shows whole designs."""
    t = FakeTime()
    c = StageClock(clock=t)
    c.tick("screen", 0, 1)
    c.tick("search", 0, 3)
    t.t += 5
    c.tick("search", 0.5, 3)
    assert c.eta_s() == 25.0 and c.text() == "searching designs 0/3, ETA 25 s"
