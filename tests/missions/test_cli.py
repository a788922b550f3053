"""The ``refswarm`` command line: listing, unknown names, exit codes, no tracebacks."""

import subprocess
import sys

from refswarm.missions.cli import EXIT_BAD_INPUT, main
from refswarm.missions.reproduce.registry import examples

CH2_NAMES = [
    "ch2-lienard-regulation",
    "ch2-lienard-tracking",
    "ch2-lienard-excessive",
    "ch2-lienard-unaware",
    "ch2-spacecraft",
    "ch2-mu-amplitude",
    "ch2-mu-rate",
]


def test_list_names_every_chapter_2_figure_group(capsys):
    assert main(["reproduce", "--list"]) == 0
    listed = [line.split()[0] for line in capsys.readouterr().out.splitlines()]
    assert all(name in listed for name in CH2_NAMES)
    assert listed == list(examples())


def test_unknown_name_exits_2_with_the_closest_names_in_one_line(capsys):
    assert main(["reproduce", "ch2-lienard-regulaton"]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1
    assert "unknown name 'ch2-lienard-regulaton'; did you mean ch2-lienard-regulation" in err
    assert sum(name in err for name in examples()) <= 3  # not the whole list
    assert main(["reproduce", "no-such-figure"]) == EXIT_BAD_INPUT
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_bad_arguments_exit_2_without_traceback():
    proc = subprocess.run(
        [sys.executable, "-m", "refswarm", "reproduce", "--bogus"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
