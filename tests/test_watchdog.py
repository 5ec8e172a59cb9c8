"""The stall guard (`jaxcable.runtime.watchdog`): an idle process is stopped with one line and exit 3; a busy
one, or one whose work reports progress, is left alone."""

import os
import subprocess
import sys

import pytest

from jaxcable.runtime.watchdog import STALL_EXIT_CODE, stall_seconds

_SCRIPT = """
import sys, time
from jaxcable.runtime.watchdog import heartbeat, stall_guard
mode = sys.argv[1]
with stall_guard("the test's wait"):
    end = time.monotonic() + 4.0
    while time.monotonic() < end:
        if mode == "idle":
            time.sleep(0.1)
        elif mode == "beating":
            time.sleep(0.2)
            heartbeat()
        else:
            sum(range(1000))
print("finished")
"""


def _run(mode: str, stall: str = "1.5"):
    environ = dict(os.environ, JAXCABLE_STALL_S=stall)
    return subprocess.run([sys.executable, "-c", _SCRIPT, mode], env=environ, capture_output=True, text=True,
                          timeout=120)


def test_an_idle_process_is_stopped_with_one_line():
    done = _run("idle")
    assert done.returncode == STALL_EXIT_CODE and "finished" not in done.stdout
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("jaxcable: error: the test's wait made no progress"), lines
    assert "please report it" in lines[0]


@pytest.mark.slow  # two fresh processes (~10 s of imports each)
@pytest.mark.parametrize("mode", ["busy", "beating"])
def test_work_that_progresses_is_left_alone(mode):
    done = _run(mode)
    assert done.returncode == 0 and done.stdout.strip() == "finished", done.stderr


def test_bad_values_are_named(monkeypatch):
    monkeypatch.setenv("JAXCABLE_STALL_S", "soon")
    with pytest.raises(ValueError, match="JAXCABLE_STALL_S='soon' is invalid"):
        stall_seconds()
