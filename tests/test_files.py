"""Faults while writing (jaxcable.io.files and jaxcable.runtime.interrupts): a folder that refuses files is
refused before computing; a signal during the computation or at any point of the writing leaves no file
and no temporary; a rerun into a folder removes the temporaries of processes that no longer run."""

import errno
import os
import signal
import subprocess
import sys
import textwrap

import pytest

from jaxcable.io import files


def test_a_read_only_folder_is_refused_before_computing(tmp_path, monkeypatch, cli, no_computation):
    """A read-only file system (EROFS on creating a file there, injected: the suite may run as root, whom
    permission bits do not stop), for a figure and for a study's output folder."""
    read_only = tmp_path / "ro"
    read_only.mkdir()
    real_open = os.open

    def refuse(path, flags, *args):
        if os.path.dirname(os.path.abspath(path)) == str(read_only) and flags & os.O_CREAT:
            raise OSError(errno.EROFS, os.strerror(errno.EROFS), path)
        return real_open(path, flags, *args)

    monkeypatch.setattr(files.os, "open", refuse)
    code, out, err = cli("modes", "--plot", read_only / "x.png")
    assert code == 2 and out == ""
    assert err.strip().splitlines() == [
        f"jaxcable: error: --plot='{read_only}/x.png' is invalid: its folder '{read_only}' is not writable "
        "(Read-only file system)"]
    study = tmp_path / "s.toml"
    study.write_text('study = "tension_sweep"\n')
    code, _, err = cli("sweep", study, "--out", read_only)
    assert code == 2 and "is not writable (Read-only file system)" in err and len(err.splitlines()) == 1
    assert os.listdir(read_only) == []


@pytest.mark.skipif(os.geteuid() == 0, reason="permission bits do not stop root")
def test_a_folder_without_write_permission_is_refused(tmp_path, cli):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        code, _, err = cli("modes", "--plot", locked / "x.png")
    finally:
        locked.chmod(0o700)
    assert code == 2 and "is not writable" in err and os.listdir(locked) == []


# A child process that writes three files with `write_atomically` and delivers a signal to itself at a
# chosen point: while staging (after half of the second file) or between the renames.
_WRITER = textwrap.dedent("""
    import os, signal, sys
    signal.signal(signal.SIGINT, signal.SIG_DFL)  # as in a terminal (a test runner's child may inherit SIG_IGN)
    from jaxcable.io import files
    from jaxcable.runtime.interrupts import handle_interrupts
    point, folder = sys.argv[1], sys.argv[2]
    real_fdopen, real_replace, state = os.fdopen, os.replace, {"writes": 0, "renames": 0}

    class Handle:
        def __init__(self, handle):
            self.handle = handle
        def __enter__(self):
            return self
        def __exit__(self, *exc):
            self.handle.close()
        def write(self, data):
            state["writes"] += 1
            self.handle.write(data[: len(data) // 2])
            if point == "staging" and state["writes"] == 2:
                os.kill(os.getpid(), signal.SIGINT)
            self.handle.write(data[len(data) // 2 :])

    def replace(source, target):
        real_replace(source, target)
        state["renames"] += 1
        if point == "renaming" and state["renames"] == 1:
            os.kill(os.getpid(), signal.SIGINT)

    files.os.fdopen = lambda fd, mode: Handle(real_fdopen(fd, mode))
    files.os.replace = replace
    with handle_interrupts():
        files.write_atomically({os.path.join(folder, f"{k}.txt"): "x" * 100000 for k in "abc"})
    print("finished")
""")


# ``jaxcable ARGS`` with SIGINT at its default disposition, as in a terminal
_AS_IN_A_TERMINAL = ("import runpy, signal, sys; signal.signal(signal.SIGINT, signal.SIG_DFL); "
                     "sys.argv = ['jaxcable', *sys.argv[1:]]; runpy.run_module('jaxcable.cli', run_name='__main__')")


def _writer(point, folder):
    return subprocess.run([sys.executable, "-c", _WRITER, point, str(folder)], capture_output=True, text=True,
                          timeout=120)


def test_a_signal_while_staging_leaves_nothing(tmp_path):
    proc = _writer("staging", tmp_path)
    assert proc.returncode == 130 and proc.stdout == ""
    assert proc.stderr.strip().splitlines() == ["jaxcable: interrupted"]
    assert os.listdir(tmp_path) == []


def test_a_signal_between_the_renames_waits_for_the_whole_set(tmp_path):
    proc = _writer("renaming", tmp_path)
    assert proc.returncode == 130 and proc.stderr.strip().splitlines() == ["jaxcable: interrupted"]
    assert sorted(os.listdir(tmp_path)) == ["a.txt", "b.txt", "c.txt"]
    assert all((tmp_path / f"{k}.txt").read_text() == "x" * 100000 for k in "abc")


def test_a_signal_during_the_computation_is_one_line_exit_130_and_nothing_written(tmp_path):
    """A sweep interrupted while it computes (SIGINT once its progress bar has started, and SIGTERM)."""
    study = tmp_path / "s.toml"
    study.write_text('study = "tension_sweep"\n[sweep]\nsegment_count = 12\nmodes = 2\n')
    out = tmp_path / "out"
    for signum, code in ((signal.SIGINT, 130), (signal.SIGTERM, 143)):
        proc = subprocess.Popen([sys.executable, "-c", _AS_IN_A_TERMINAL, "sweep", study, "--out", out],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                env={**os.environ, "JAXCABLE_NO_CACHE": "1"})
        assert proc.stderr.read(len("\rtension_sweep")).strip() == "tension_sweep"  # the progress bar: computing
        proc.send_signal(signum)
        stdout, stderr = proc.communicate(timeout=120)
        assert proc.returncode == code and stdout == ""
        assert stderr.strip().splitlines()[-1] == "jaxcable: interrupted" and "Traceback" not in stderr
        assert os.listdir(out) == []


def test_a_rerun_removes_the_temporaries_of_dead_processes(tmp_path):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True).stdout.strip()
    stale = tmp_path / f".jaxcable-{dead}-0123abcd.part"
    alive = tmp_path / f".jaxcable-{os.getppid()}-89abcdef.part"  # a running process's: kept
    other = tmp_path / "tmpx.part"  # not of jaxcable's naming: kept
    for path in (stale, alive, other):
        path.write_text("half")
    files.write_atomically({str(tmp_path / "result.json"): "{}"})
    assert sorted(os.listdir(tmp_path)) == sorted([alive.name, other.name, "result.json"])


def test_a_folder_output_is_staged_renamed_into_place_and_replaces_the_previous_one(tmp_path):
    """A Zarr store is a folder: written into a registered temporary folder, renamed with the set's files,
    an earlier store of that name replaced whole; a writer that fails leaves neither files nor folders."""
    def store(marker):
        def write(path):
            os.mkdir(path)
            (tmp_path / path / "data").write_text(marker)
        return write

    target = tmp_path / "r.zarr"
    files.write_atomically({str(target): store("one"), str(tmp_path / "r.json"): "{}"})
    files.write_atomically({str(target): store("two"), str(tmp_path / "r.json"): "[]"})
    assert (target / "data").read_text() == "two" and sorted(os.listdir(target)) == ["data"]
    assert sorted(os.listdir(tmp_path)) == ["r.json", "r.zarr"]

    def broken(path):
        os.mkdir(path)
        (tmp_path / path / "half").write_text("x")
        raise OSError(errno.ENOSPC, "No space left on device")

    with pytest.raises(OSError):
        files.write_atomically({str(tmp_path / "s.json"): "{}", str(tmp_path / "s.zarr"): broken})
    assert sorted(os.listdir(tmp_path)) == ["r.json", "r.zarr"]  # no s.*, no temporary file or folder
    assert files.check_writable(str(target), "out", folder_output=True) == str(target)
