"""The bundled example checks cleanly through the command line."""

from __future__ import annotations

from picc.cli.main import main


def test_example_checks_clean(capsys) -> None:
    assert main(["check", "examples/platoon/platoon.pi"]) == 0
    assert "ok" in capsys.readouterr().err


def test_missing_file_is_usage_error(capsys) -> None:
    assert main(["check", "does/not/exist.pi"]) == 2
    assert "error[F0001]" in capsys.readouterr().err
