"""evaluation.progress: a bar on a terminal, timed lines in a log, nothing when quiet."""

import io
import time

import pytest

from evaluation import cli
from evaluation.progress import Progress


class Terminal(io.StringIO):
    def isatty(self):
        return True


class Clock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


def test_a_log_gets_lines_with_what_runs_how_far_and_the_time_left():
    log, clock = io.StringIO(), Clock()
    progress = Progress(log, interval=60.0, clock=clock)
    progress.label = "rlasa"
    progress(0, 4)
    clock.now += 20.0
    progress(1, 4)  # no line: the next timed line is due after the interval
    assert log.getvalue() == "rlasa: 0/4 trials done, 0 s elapsed\n"
    assert progress.status() == "rlasa: 1/4 trials done, 20 s elapsed, about 60 s left"
    clock.now += 100.0
    progress(4, 4)
    assert log.getvalue().splitlines()[-1] == "rlasa: 4/4 trials done, 2.0 min elapsed"


def test_a_log_gets_a_line_every_interval_while_one_trial_runs():
    log = io.StringIO()
    progress = Progress(log, interval=0.05)
    progress.label = "adapt"
    progress(0, 1)
    time.sleep(0.5)
    progress(1, 1)
    lines = log.getvalue().splitlines()
    assert len(lines) >= 4, lines  # the start, timed lines from the background, the end
    assert all(line.startswith("adapt: ") for line in lines)
    assert lines[-1].startswith("adapt: 1/1 trials done")
    count = len(log.getvalue())
    time.sleep(0.2)
    assert len(log.getvalue()) == count  # stopped when the work ended


def test_a_terminal_gets_one_redrawn_bar():
    tty = Terminal()
    progress = Progress(tty, clock=Clock())
    progress.label = "compare"
    for done in range(3):
        progress(done, 2)
    out = tty.getvalue()
    assert out.count("\r") == 3 and out.endswith("\n") and out.count("\n") == 1
    assert "[" + "#" * 30 + "] compare: 2/2 trials done" in out


def test_quiet_writes_nothing():
    for stream in (Terminal(), io.StringIO()):
        progress = Progress(stream, enabled=False)
        progress(0, 2)
        progress(2, 2)
        assert stream.getvalue() == ""


def test_interval_must_be_positive():
    with pytest.raises(ValueError, match="interval must be > 0 seconds; found 0"):
        Progress(io.StringIO(), interval=0)


def test_spd_eval_reports_progress_in_a_log_unless_quiet(tmp_path, capsys):
    assert cli.main(["reproduce", "--quick", "--no-plots", "--methods", "spd-dmp",
                     "--out", str(tmp_path / "a")]) == 0
    err = capsys.readouterr().err
    assert "reproduce: 0/1 trials done" in err and "reproduce: 1/1 trials done" in err
    assert cli.main(["reproduce", "--quick", "--no-plots", "--methods", "spd-dmp", "--quiet",
                     "--out", str(tmp_path / "b")]) == 0
    assert "trials done" not in capsys.readouterr().err
