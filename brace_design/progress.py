"""The anchor search's progress on the console: what it is doing, counts and an ETA.

The search reports ``progress(stage, done, total, best)`` (``anchors``): the wider search the
stages ``"rings"`` (re-fitting candidate rings), ``"screen"`` (ring heights x actuator families)
and ``"search"`` with done / total = designs optimised in full so far; the fixed-ring search
``"start"``, ``"search"`` with done / total = differential-evolution generations, then
``"polish"``, ``"verify"``, ``"repair"``, ``"catalogue"``. :class:`StageClock` turns those ticks
into one line such as ``"searching designs 2/3, ETA 20 s"``: the ETA is the measured time per
step of the current stage times the steps left, counting down between ticks, never a guess
before a step has been measured. :func:`search_progress` shows it live (rich) on a terminal and
as a line per step otherwise (logs, CI), so the display is never an empty bar for minutes.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field

from rich.console import Console
from rich.progress import BarColumn, Progress, ProgressColumn, SpinnerColumn, TextColumn
from rich.text import Text

__all__ = ["StageClock", "search_progress", "eta_words"]

#: stage -> words; "search" depends on the search (designs or generations)
_WORDS = {"rings": "re-fitting the rings at candidate heights",
          "screen": "screening ring heights x actuators",
          "start": "local searches from the baseline layouts",
          "polish": "polishing the best layout", "verify": "verifying on the dense pose set",
          "repair": "repairing poses the dense check caught",
          "catalogue": "trying catalogue actuators",
          "fixes": "evaluating fixes (lowered amplitudes)", "refit": "re-fitting the chosen rings"}


def eta_words(seconds: float) -> str:
    """``"ETA 20 s"`` / ``"ETA 2 min 5 s"``; ``"finishing"`` once the estimate has run out."""
    if seconds <= 0.5:
        return "finishing"
    s = int(round(seconds))
    return f"ETA {s} s" if s < 60 else f"ETA {s // 60} min {s % 60} s"


@dataclass
class StageClock:
    """Counts and ETA of the search's ticks (times in s from ``clock``, monotonic).

    stage / done / total: the last tick. t_stage: when the stage started; t_first, done_first:
    the first tick of the stage with a count; t_last: the last tick with a new count. wide: the
    ticks come from the wider search (its "search" counts designs, not generations)."""

    clock: Callable[[], float] = time.monotonic
    stage: str = ""
    done: float = 0.0
    total: int = 0
    wide: bool = False
    t_stage: float = 0.0
    t_first: float = math.nan
    done_first: float = 0.0
    t_last: float = math.nan
    _seen: set = field(default_factory=set)

    def tick(self, stage: str, done: float, total: int) -> None:
        """One report of the search; ``done`` may be fractional (a design part-way through)."""
        now = self.clock()
        if stage in ("rings", "screen"):
            self.wide = True
        if stage != self.stage:
            self.stage, self.t_stage = stage, now
            self.t_first, self.done_first, self.t_last = math.nan, float(done), math.nan
        if total and total > 1 and stage not in _WORDS:
            if math.isnan(self.t_first):
                self.t_first, self.done_first = now, float(done)
            if float(done) != self.done or math.isnan(self.t_last):
                self.t_last = now
        self.done, self.total = float(done), int(total or 0)

    def counted(self) -> bool:
        """Whether the current stage has steps to count (total > 1; the fixed search's "start"
        announces the generations to come, it does not count them)."""
        return self.total > 1 and self.stage not in _WORDS

    def words(self) -> str:
        if self.stage == "search":
            return "searching designs" if self.wide else "search generation"
        return _WORDS.get(self.stage, self.stage)

    def eta_s(self, now: float | None = None) -> float | None:
        """Seconds left in the current stage from its measured rate, or None before a step has
        been measured."""
        now = self.clock() if now is None else now
        steps = self.done - self.done_first
        if not self.counted() or steps <= 0 or math.isnan(self.t_first):
            return None
        per_step = (self.t_last - self.t_first) / steps
        return max(0.0, (self.total - self.done) * per_step - (now - self.t_last))

    def text(self, now: float | None = None) -> str:
        """``"searching designs 2/3, ETA 20 s"``; a stage without counts: its words and the
        seconds it has run."""
        now = self.clock() if now is None else now
        if not self.stage:
            return "preparing the search (trunk field, baseline layouts)"
        if not self.counted():
            return f"{self.words()} ({now - self.t_stage:.0f} s)"
        eta = self.eta_s(now)
        return (f"{self.words()} {int(self.done + 1e-9)}/{self.total}, "
                + (eta_words(eta) if eta is not None else "ETA after the first step"))


class _ClockColumn(ProgressColumn):
    """The clock's line, re-rendered at every refresh so the ETA counts down between ticks."""

    def __init__(self, clock: StageClock):
        super().__init__()
        self.clock = clock

    def render(self, task) -> Text:
        return Text(self.clock.text())


class _ElapsedColumn(ProgressColumn):
    """Seconds since the search started (one clock for every stage's task)."""

    def __init__(self, clock: StageClock, t0: float):
        super().__init__()
        self.clock, self.t0 = clock, t0

    def render(self, task) -> Text:
        s = int(self.clock.clock() - self.t0)
        return Text(f"{s // 60}:{s % 60:02d}", style="progress.elapsed")


@contextmanager
def search_progress(console: Console, *, disable: bool = False,
                    note_every_s: float = 5.0) -> Iterator[Callable]:
    """A ``progress(stage, done, total, best)`` callback for the anchor search, shown on
    ``console`` while the block runs: live (spinner, the clock's line, a bar of the counted steps
    - pulsing for a stage without counts -, best objective, time since the start) on a terminal;
    on anything else a line at each new stage and at most every ``note_every_s`` seconds within
    one. ``disable``: no display at all."""
    clock = StageClock()
    t0 = clock.clock()
    if disable:
        yield lambda *a: None
        return
    if not console.is_terminal:
        last = {"stage": None, "t": -math.inf, "done": None}

        def note(stage, done, total, best):
            clock.tick(stage, done, total)
            now = clock.clock()
            if stage != last["stage"] or (done != last["done"] and now - last["t"] >= note_every_s):
                words = clock.text(now) if clock.counted() else clock.words()
                console.print(f"  [{now - t0:4.0f} s] {words}"
                              + ("" if best != best else f", objective {best:.3f}"))
                last.update(stage=stage, t=now, done=done)
        yield note
        return
    with Progress(SpinnerColumn(), _ClockColumn(clock), BarColumn(bar_width=24),
                  TextColumn("{task.fields[best]}"), _ElapsedColumn(clock, t0), console=console,
                  transient=True) as prog:
        # one task per stage: a rich task's total cannot go back to None (pulsing), and a
        # finished one would freeze
        cur = {"stage": None, "task": prog.add_task("search", total=None, best="")}

        def tick(stage, done, total, best):
            clock.tick(stage, done, total)
            if stage != cur["stage"]:
                prog.update(cur["task"], visible=False)
                cur["task"] = prog.add_task(stage, total=total if clock.counted() else None, best="")
                cur["stage"] = stage
            prog.update(cur["task"], completed=done if clock.counted() else 0,
                        best="" if best != best else f"objective {best:.3f}")
        yield tick
