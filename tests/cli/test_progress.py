"""Progress on a terminal only: a tqdm bar on stderr for the long commands,
none with --no-progress, none under --json, none when stderr is not a terminal."""

from __future__ import annotations

import fcntl
import os
import pty
import struct
import subprocess
import sys
import termios

import pytest

from tests.cli.conftest import ROOT

SPEC = str(ROOT / "examples/platoon/platoon.pi")
LONG = {
    # the paper's four-joiner experiment, stopped after a few seconds' worth of states
    "verify": ["verify", SPEC, "--instance",
               "Leader, Follower x4, Joiner@2, Joiner@3, Joiner@4, Joiner@5",
               "--max-states", "15000"],
    "simulate": ["simulate", str(ROOT / "examples/platoon/homogeneous.toml"),
                 "--duration", "8"],
}
MARK = {"verify": "verifying", "simulate": "simulating"}


def _stderr_on_a_terminal(args: list[str], env: dict[str, str]) -> tuple[int, str]:
    master, slave = pty.openpty()
    # a terminal 100 columns wide (a fresh pty is 0 x 0, where tqdm draws nothing)
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 30, 100, 0, 0))
    try:
        proc = subprocess.Popen([sys.executable, "-m", "picc", *args], cwd=ROOT, env=env,
                                stdout=subprocess.DEVNULL, stderr=slave)
        os.close(slave)
        chunks = []
        while True:
            try:
                data = os.read(master, 4096)
            except OSError:          # the terminal closed with the process
                break
            if not data:
                break
            chunks.append(data)
        code = proc.wait(timeout=300)
    finally:
        os.close(master)
    return code, b"".join(chunks).decode(errors="replace")


@pytest.mark.parametrize("name", sorted(LONG))
def test_a_bar_on_a_terminal_and_none_when_asked(name: str, picc_env: dict[str, str]) -> None:
    code, err = _stderr_on_a_terminal(LONG[name], picc_env)
    assert code in (0, 2), err            # verify stops at its state bound: unknown, exit 2
    assert MARK[name] in err and ("states/s" in err or " s sim" in err), err
    for flag in ("--no-progress", "--json"):
        code, err = _stderr_on_a_terminal([*LONG[name], flag], picc_env)
        assert MARK[name] not in err, (flag, err)


@pytest.mark.parametrize("name", sorted(LONG))
def test_no_bar_when_stderr_is_not_a_terminal(name: str, picc_env: dict[str, str]) -> None:
    run = subprocess.run([sys.executable, "-m", "picc", *LONG[name]], cwd=ROOT, env=picc_env,
                         capture_output=True, text=True, timeout=300, check=False)
    assert MARK[name] not in run.stderr


CAMPAIGN = """[campaign]
name = "tiny-{cmd}"
scenario = "{scenario}"

[set]
"scenario.duration_s" = 2.0

[axes]
{axes}

[requirements]
safe_gap = "always (gap >= 2.0)"

[falsify]
requirement = "safe_gap"
budget = 5
seed = 1
"""
AXES = {"sweep": "seed = { from = 1, to = 3 }",
        "falsify": '"defaults.speed_m_s" = { from = 20.0, to = 30.0 }'}


@pytest.mark.parametrize("cmd", ["sweep", "falsify"])
def test_campaigns_count_their_runs_on_a_terminal_only(cmd: str, picc_env: dict[str, str],
                                                       tmp_path) -> None:
    """picc sweep and picc falsify: a bar of runs, none with --no-progress or --json."""
    path = tmp_path / "c.toml"
    path.write_text(CAMPAIGN.format(cmd=cmd, scenario=ROOT / "examples/platoon/homogeneous.toml",
                                    axes=AXES[cmd]), encoding="utf-8")
    mark = "tiny-sweep" if cmd == "sweep" else "falsify safe_gap"
    total = 3 if cmd == "sweep" else 5              # the bar's total: the runs, the budget
    for k, extra in enumerate(([], ["--no-progress"], ["--json"])):
        args = [cmd, str(path), "--workers", "0", "--out", str(tmp_path / f"o{k}"), *extra]
        code, err = _stderr_on_a_terminal(args, picc_env)
        assert code == 0, err
        shown = mark in err and "run/s" in err and f"/{total} [" in err
        assert shown == (not extra), (extra, err)
