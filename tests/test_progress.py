"""relaymap/progress.py: the world's progress line parsed, and a bar on a terminal or plain lines otherwise."""
import io

from relaymap import progress
from world.faults import parse_request

LINE = "progress: t=120.0 iteration=3 coverage=45.2 wall=30.1 rtf=3.99 live=0,1,2 cap_t=900 cap_iterations=8\n"


class Stream(io.StringIO):
    def __init__(self, tty: bool):
        super().__init__()
        self.tty = tty

    def isatty(self):
        return self.tty


def test_the_worlds_progress_line_is_parsed_field_by_field():
    p = progress.parse(LINE)
    assert p == progress.Progress(t=120.0, iteration=3, coverage=45.2, wall=30.1, rtf=3.99, live=(0, 1, 2),
                                  cap_t=900.0, cap_iterations=8)
    assert progress.parse("progress: t=1.0 iteration=0 coverage=0.0 wall=0.5 rtf=2.00 live=").live == ()
    assert progress.parse("progress: t=1.0 iteration=0 coverage=0.0 wall=0.5 rtf=2.00 live=0").cap_t is None


def test_other_lines_and_broken_reports_are_not_progress():
    for line in ("world: waiting for central and 2 robots", "progress: iteration 2 | coverage 40 %",
                 "progress: t=x iteration=3 coverage=1 wall=1 rtf=1 live=0",  # a field that is not a number
                 "progress: iteration=3 coverage=1 wall=1 rtf=1 live=0",  # t missing
                 "progress: " + "t=1 " * 400, "@fault 1 kill robot2", ""):
        assert progress.parse(line) is None, line
    assert parse_request(LINE) is None  # and the supervisor leaves it alone (it handles only fault requests)


def test_plain_lines_when_the_stream_is_not_a_terminal():
    printed, stream = [], Stream(tty=False)
    shown = progress.RunProgress(stream, printed.append)
    shown.update(progress.parse(LINE))
    shown.write("world: central ended the run: no frontiers left")
    shown.close()
    assert printed == ["progress: iteration 3 | coverage  45.2 % | sim   120.0 of 900 s | wall   30.1 s | "
                       "rtf  3.99x | live [0, 1, 2]", "world: central ended the run: no frontiers left"]
    assert stream.getvalue() == ""  # no bar codes in a log


def test_a_bar_over_sim_time_when_the_stream_is_a_terminal():
    printed, stream = [], Stream(tty=True)
    shown = progress.RunProgress(stream, printed.append)
    shown.update(progress.parse(LINE))
    shown.write("world: fault kill:robot2@120s at sim 120.0 s")
    shown.update(progress.parse(LINE.replace("t=120.0", "t=450.0").replace("coverage=45.2", "coverage=80.5")))
    shown.close()
    out = stream.getvalue()
    assert printed == []  # everything went to the terminal, through the bar
    assert "450/900 sim s" in out and " 50%|" in out
    assert "iteration 3, coverage 80.5 %, rtf 3.99x, live 0,1,2" in out
    assert "world: fault kill:robot2@120s at sim 120.0 s" in out


def test_a_sweep_prints_runs_done_and_time_left_without_a_terminal():
    now = [100.0]
    printed = []
    shown = progress.SweepProgress(4, kept=1, stream=Stream(tty=False), print_fn=printed.append, clock=lambda: now[0])
    assert shown.left_s() is None
    now[0] = 160.0
    shown.run_done("n2_r3_s2: completion 90.0 %")
    now[0] = 220.0
    shown.run_done("n2_r3_s3: completion 91.0 %")
    shown.run_done("n2_r3_s4: failed (exit 3)")
    # the kept run counts as done, not toward the rate: 60 s a run, one left after the first
    assert printed == ["sweep: run 2/4 done: n2_r3_s2: completion 90.0 %; about 2 min 0 s left",
                       "sweep: run 3/4 done: n2_r3_s3: completion 91.0 %; about 1 min 0 s left",
                       "sweep: run 4/4 done: n2_r3_s4: failed (exit 3)"]


def test_a_sweep_draws_a_bar_over_runs_on_a_terminal():
    stream, printed = Stream(tty=True), []
    shown = progress.SweepProgress(3, stream=stream, print_fn=printed.append)
    shown.run_done("n1_r3_s1: completion 50.0 %")
    shown.close()
    out = stream.getvalue()
    assert printed == [] and "1/3" in out and "sweep: n1_r3_s1: completion 50.0 %" in out


def test_streams_without_isatty_are_not_terminals():
    class Closed(io.StringIO):
        def isatty(self):
            raise ValueError("I/O operation on closed file")

    assert not progress.is_terminal(object()) and not progress.is_terminal(Closed())
    assert progress.is_terminal(Stream(tty=True))
