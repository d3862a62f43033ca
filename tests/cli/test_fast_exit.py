"""picc ends with os._exit once its output is flushed (the interpreter's
shutdown cost seconds after a large check): every byte still arrives, with
the right status, and nothing is kept alive for in-process callers."""

from __future__ import annotations

import json
from pathlib import Path

from picc.cli import main as cli_main
from tests.cli.conftest import ROOT, picc


def _many_errors(n: int) -> str:
    # each behavior calls an undefined process: one error per behavior
    return "".join(f"behavior B{i} {{\n    B{i} = 'x . Nowhere{i}\n}}\n" for i in range(n))


def test_a_large_json_report_arrives_whole_with_status_1(tmp_path: Path,
                                                        picc_env: dict[str, str]) -> None:
    spec = tmp_path / "bad.pi"
    spec.write_text(_many_errors(600), encoding="utf-8")
    run = picc(["check", "--format", "json", str(spec)], picc_env)
    assert run.returncode == 1
    assert len(run.stdout) > 65536                # more than a pipe's buffer
    report = json.loads(run.stdout)
    assert len(report) >= 600


def test_text_diagnostics_and_ok_lines_arrive_on_stderr(tmp_path: Path,
                                                        picc_env: dict[str, str]) -> None:
    spec = tmp_path / "bad.pi"
    spec.write_text(_many_errors(3), encoding="utf-8")
    run = picc(["check", str(spec)], picc_env)
    assert run.returncode == 1 and run.stderr.count("error[") >= 3
    ok = picc(["check", str(ROOT / "examples/platoon/platoon.pi")], picc_env)
    assert ok.returncode == 0 and ok.stderr.strip().endswith(": ok")


def test_in_process_calls_keep_nothing_alive() -> None:
    before = len(cli_main._LEFT_TO_EXIT)
    assert cli_main.main(["check", str(ROOT / "examples/platoon/platoon.pi")]) == 0
    assert len(cli_main._LEFT_TO_EXIT) == before == 0
