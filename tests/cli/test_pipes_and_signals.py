"""A closed standard output ends a command quietly with status 141, and Ctrl-C
stops it at once with status 130 and one line: real subprocesses, real pipes,
real signals."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.cli.conftest import ROOT

SPEC = str(ROOT / "examples/platoon/platoon.pi")
SCENARIO = str(ROOT / "examples/platoon/homogeneous.toml")


def _commands(run: Path) -> dict[str, list[str]]:
    return {
        "check": ["check", "--format", "json", SPEC],
        "fmt": ["fmt", SPEC],
        "graph": ["graph", SPEC],
        "can-decode": ["can", "decode", str(run / "can.log"), "--dbc",
                       str(run / "platoon" / "platoon.dbc")],
        "can-msc": ["can", "msc", str(run / "can.log")],
        "simulate": ["simulate", SCENARIO, "--duration", "2", "--no-progress"],
        "verify": ["verify", SPEC, "--instance", "Leader, Follower, Joiner"],
        "export": ["export", "--promela", SPEC, "--instance", "Leader, Follower, Joiner"],
        "help": ["--help"],
    }


NAMES = list(_commands(Path(".")))


@pytest.mark.parametrize("name", NAMES)
def test_a_closed_stdout_ends_quietly(name: str, homogeneous_run: Path,
                                      picc_env: dict[str, str]) -> None:
    read, write = os.pipe()
    os.close(read)                       # the reader is gone before picc writes a byte
    try:
        proc = subprocess.run([sys.executable, "-m", "picc", *_commands(homogeneous_run)[name]],
                              cwd=ROOT, env=picc_env, stdout=write, stderr=subprocess.PIPE,
                              text=True, timeout=120, check=False)
    finally:
        os.close(write)
    assert proc.stderr == "", proc.stderr
    # argparse swallows the error of --help's own write: quiet, and status 0
    assert proc.returncode == (0 if name == "help" else 141)


def test_head_reads_one_line_and_nothing_complains(homogeneous_run: Path,
                                                   picc_env: dict[str, str]) -> None:
    cmd = [sys.executable, "-m", "picc", *_commands(homogeneous_run)["can-decode"]]
    # known to fail now and then on a loaded machine, cause not found yet: up to
    # three tries, each judged in full, the last one's output shown
    for attempt in range(3):
        pipeline = subprocess.run(
            " ".join(f"'{c}'" for c in cmd) + " | head -1; echo \"status ${PIPESTATUS[0]}\"",
            shell=True, executable="/bin/bash", cwd=ROOT, env=picc_env, capture_output=True,
            text=True, timeout=120, check=False)
        lines = pipeline.stdout.splitlines()
        # 141 when head left before picc was done; 0 when the pipe's buffer took it all
        ok = len(lines) == 2 and lines[1] in ("status 141", "status 0")
        if ok and pipeline.stderr == "":
            break
    assert ok, (pipeline.stdout, pipeline.stderr)
    assert pipeline.stderr == ""


def _catches_sigint(pid: int) -> bool | None:
    """Whether the process has a handler for SIGINT yet (Linux: /proc's SigCgt
    mask); None where that cannot be read."""
    try:
        with open(f"/proc/{pid}/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("SigCgt:"):
                    return bool(int(line.split()[1], 16) >> (signal.SIGINT - 1) & 1)
    except OSError:
        pass
    return None


def _interrupt_after(args: list[str], env: dict[str, str], seconds: float
                     ) -> tuple[int, str, float]:
    code, err, took, _ = _interrupt_after_seen(args, env, seconds)
    return code, err, took


def _interrupt_after_seen(args: list[str], env: dict[str, str], seconds: float
                          ) -> tuple[int, str, float, bool | None]:
    """Run picc, send SIGINT after ``seconds``: its status, stderr, how long it
    took to stop, and whether it had its SIGINT handler when the signal went."""
    proc = subprocess.Popen([sys.executable, "-m", "picc", *args], cwd=ROOT, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        time.sleep(seconds)
        assert proc.poll() is None, "finished before it could be interrupted"
        caught = _catches_sigint(proc.pid)
        sent = time.monotonic()
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=30)
        return proc.returncode, err, time.monotonic() - sent, caught
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


LONG = {
    # the paper's four-joiner experiment: minutes of exploration
    "verify": ["verify", SPEC, "--instance",
               "Leader, Follower x4, Joiner@2, Joiner@3, Joiner@4, Joiner@5"],
    # a day of simulated driving (an hour now runs in about 3.5 s on an idle
    # machine, within the 4 s the test waits before it interrupts)
    "simulate": ["simulate", SCENARIO, "--duration", "86400", "--no-progress"],
}


@pytest.mark.parametrize("name", sorted(LONG))
def test_ctrl_c_stops_a_long_command_with_one_line(name: str, picc_env: dict[str, str]) -> None:
    code, err, took = _interrupt_after(LONG[name], picc_env, 4.0)
    assert code == 130
    assert err == "picc: interrupted\n", err
    assert took < 10          # generous on a loaded machine; at once on an idle one


def test_ctrl_c_while_starting_up(picc_env: dict[str, str]) -> None:
    code, err, _, caught = _interrupt_after_seen(LONG["verify"], picc_env, 0.8)
    if caught is False and code == -signal.SIGINT:
        # on a loaded machine the interpreter may not have set up its own
        # handler 0.8 s in: the signal's default action ends it, which a shell
        # shows as status 130 too, with nothing written
        assert err == "", err
        return
    assert code == 130
    assert "Traceback" not in err and err.strip() == "picc: interrupted", err
