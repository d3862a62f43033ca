"""What the process checks say: the wording a user relies on."""

from __future__ import annotations

from pathlib import Path

from picc.driver import check_file
from tests.frontend.corpus_util import CORPUS


def _messages(tmp_path: Path, text: str) -> list[tuple[str, str, tuple[str, ...]]]:
    path = tmp_path / "m.pi"
    path.write_text(text, encoding="utf-8")
    return [(d.code, d.message, tuple(n.message for n in d.notes))
            for d in check_file(str(path)).diags.sorted()]


def test_arity_names_the_parameters_and_points_at_the_definition(tmp_path: Path) -> None:
    [(code, message, notes)] = _messages(tmp_path, "behavior A {\n    A = (new u) Two(u)\n"
                                         "    Two(y, z) = y(v) . 'z<v> . A\n}\n")
    assert code == "E0106"
    assert message == "`Two` takes 2 arguments (y, z), but this call gives 1"
    assert notes == ("`Two` is defined here",)


def test_zero_ary_call_with_or_without_parentheses(tmp_path: Path) -> None:
    assert _messages(tmp_path, "behavior A {\n    A = tau . B() || tau . B\n    B() = 'drive . A\n}\n") == []


def test_call_into_another_behavior_changes_role(tmp_path: Path) -> None:
    text = ("behavior A {\n    A = 'drive . B\n}\nbehavior B {\n    B = 'keep_dist . Helper\n"
            "    Helper = tau . A\n}\n")
    assert _messages(tmp_path, text) == []


def test_local_definitions_are_not_visible_from_other_behaviors(tmp_path: Path) -> None:
    text = ("behavior A {\n    A = 'drive . Helper\n}\nbehavior B {\n    B = 'keep_dist . Helper\n"
            "    Helper = tau . B\n}\n")
    [(code, message, _)] = _messages(tmp_path, text)
    assert code == "E0105" and "`Helper` is not defined in behavior `A`" in message


def test_did_you_mean_for_free_names(tmp_path: Path) -> None:
    [(code, message, _)] = _messages(tmp_path, "behavior A {\n    A = get_idd(i) . 'set_ldr<i> . A\n}\n")
    assert code == "E0104" and message.endswith("did you mean `get_id`?")


def test_no_suggestion_when_nothing_is_close(tmp_path: Path) -> None:
    [(code, message, _)] = _messages(tmp_path, "behavior A {\n    A = 'qqqqqqqq . A\n}\n")
    assert code == "E0104" and "did you mean" not in message


def test_command_as_input_says_how_to_write_it(tmp_path: Path) -> None:
    [(code, message, notes)] = _messages(tmp_path, "behavior A {\n    A = get_ldr(l) . set_ldr(l) . A\n}\n")
    assert code == "E0107"
    assert message == "`set_ldr` is a command, used as an output (`'set_ldr<l>`), not as an input"
    assert notes == ("`set_ldr` is declared here as a command",)


def test_query_as_output_and_service_as_input(tmp_path: Path) -> None:
    msgs = _messages(tmp_path, "behavior A {\n    A = 'get_id<x> . A\n}\n")
    assert any(c == "E0107" and "`get_id` is a query, used as an input (`get_id(x)`)" in m
               for c, m, _ in msgs)
    msgs = _messages(tmp_path, "behavior A {\n    A = (new z) join_ok(z) . A\n}\n")
    assert [(c, "reply channel" in m) for c, m, _ in msgs] == [("E0107", True)]


def test_binding_broadcast_says_why(tmp_path: Path) -> None:
    [(code, message, _)] = _messages(tmp_path, "behavior A {\n    A = r(b) . 'b<b> . A\n}\n")
    assert code == "E0103" and "broadcast channel" in message and "by an input" in message


def test_signals_go_either_way(tmp_path: Path) -> None:
    text = "behavior A {\n    A = 'align_start . align_done . merge_done . 'merge_start . A\n}\n"
    assert _messages(tmp_path, text) == []


def test_own_interface_replaces_the_builtin_one(tmp_path: Path) -> None:
    text = "interface mine {\n    command honk\n}\nbehavior A {\n    A = 'honk . 'drive . A\n}\n"
    [(code, message, _)] = _messages(tmp_path, text)
    assert code == "E0104" and "`drive`" in message and "the interface in force" in message


def test_shadowed_interface_name_is_a_local_channel(tmp_path: Path) -> None:
    # a parameter named like a command is an ordinary channel: no direction check
    assert _messages(tmp_path, "behavior A {\n    A = (new c) P(c)\n    P(drive) = drive(x) . 'x . A\n}\n") == []


def test_mutual_recursion_is_reported_once_with_its_cycle(tmp_path: Path) -> None:
    msgs = _messages(tmp_path, "behavior A {\n    A = B\n    B = C + tau . A\n    C = A\n}\n")
    assert [(c, "(A -> B -> C -> A)" in m) for c, m, _ in msgs] == [("E0111", True)]


def test_replication_through_calls(tmp_path: Path) -> None:
    ok = "behavior A {\n    A = (new x) !L(x)\n    L(x) = M(x)\n    M(x) = x(y) . 'y\n}\n"
    assert _messages(tmp_path, ok) == []
    bad = "behavior A {\n    A = (new x) !L(x)\n    L(x) = M(x)\n    M(x) = 'x\n}\n"
    [(code, message, _)] = _messages(tmp_path, bad)
    assert code == "E0110" and "`L` starts with an output" in message


def test_corrected_paper_has_no_diagnostic() -> None:
    result = check_file(str(Path(__file__).resolve().parents[2] / "examples/platoon/platoon.pi"))
    assert list(result.diags) == [] and result.ok


def test_literal_paper_has_one_diagnostic_per_slip() -> None:
    result = check_file(str(CORPUS / "static_error" / "paper_literal.pi"))
    got = [(d.code, d.span.line, d.message) for d in result.diags.sorted()]
    assert got == [
        ("E0106", 24, "`Wait` takes 1 argument (y), but this call gives 0"),
        ("W0101", 25, "parameter `ldr` of `Rcv_Ldr` is never used"),
        ("E0106", 36, "`Merge` takes 1 argument (y), but this call gives 0"),
        ("E0107", 38, "`set_ldr` is a command, used as an output (`'set_ldr<ldr>`), not as an input"),
    ]
