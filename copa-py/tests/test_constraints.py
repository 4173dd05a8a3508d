"""Constraint parsing and solving from Python on the shipped hammer fixtures: the text and JSON
forms agree, the solve meets every constraint, and a bad sentence names its line."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import copa

FIXTURES = Path(__file__).resolve().parents[2] / "fixtures" / "constraints"


@pytest.fixture(scope="module")
def elements() -> dict:
    return json.loads((FIXTURES / "hammer.elements.json").read_text())


def test_text_and_json_forms_parse_to_the_same_constraints(elements: dict) -> None:
    text = copa.parse_constraints((FIXTURES / "hammer.constraints.txt").read_text(), elements)
    js = copa.parse_constraints((FIXTURES / "hammer.constraints.json").read_text(), elements["elements"])
    assert len(text) == 3 and text.constraints == js.constraints
    assert text.constraints[0] == "Vector 2 and Vector 3 are on the same line, with the opposite direction."
    assert text.actions == js.actions == ["Move down 6 cm."]
    # The canonical text parses back to the same set.
    assert copa.parse_constraints(text.to_text(), elements).constraints == text.constraints
    assert json.loads(text.to_json())["constraints"][0]["type"] == "same_line"


def test_the_hammer_solve_meets_every_constraint(elements: dict) -> None:
    cs = copa.parse_constraints((FIXTURES / "hammer.constraints.txt").read_text(), elements)
    r = copa.solve(elements, cs)
    assert r["status"] == "converged" and r["converged"]
    assert r["loss"] < 1e-9
    assert len(r["residuals"]) == 3
    assert all(x["loss"] < 1e-9 for x in r["residuals"])
    t, hand = r["transform"], r["pose"]
    np.testing.assert_allclose(hand, t @ r["hand_before"], atol=1e-12)
    np.testing.assert_allclose(r["hand_before"][:3, 3], [0.38, -0.20, 0.16])
    # The head's point (Vector 2's tip) ends 5 cm above the nail's tip, on the nail's line.
    head_tip = t @ np.array([0.47, -0.17, 0.10, 1.0])
    head_tail = t @ np.array([0.47, -0.23, 0.10, 1.0])
    np.testing.assert_allclose(head_tip[:3], [0.62, 0.12, 0.17], atol=1e-6)
    np.testing.assert_allclose(head_tail[:2], [0.62, 0.12], atol=1e-6)
    (n1, p1, g1, a1), (n2, p2, g2, a2) = r["steps"]
    assert (n1, g1, a1) == ("P1", "closed", None) and (n2, g2, a2) == ("P2", "closed", "Move down 6 cm.")
    np.testing.assert_allclose(p1, hand, atol=1e-12)
    np.testing.assert_allclose(p2[:3, 3] - p1[:3, 3], [0.0, 0.0, -0.06], atol=1e-12)


def test_unsatisfiable_constraints_are_a_status_not_an_error(elements: dict) -> None:
    text = """<Start Constraint>
1. Point 2 is 10 cm above the table surface.
2. Point 2 is 30 cm above the table surface.
<End Constraint>"""
    r = copa.solve(elements, text)
    assert r["status"] != "converged" and not r["converged"]
    assert r["loss"] > 0.05


def test_a_bad_sentence_names_its_line(elements: dict) -> None:
    text = """Analysis: the head must hit the nail.

<Start Constraint>
1. Vector 2 and Vector 3 are on the same line, with the opposite direction.
2. Vector 2 dances around Vector 3.
<End Constraint>"""
    with pytest.raises(copa.ConstraintError, match="line 5") as e:
        copa.parse_constraints(text, elements)
    assert e.value.line == 5
    assert isinstance(e.value, ValueError) and isinstance(e.value, copa.CopaError)
    assert "dances" in str(e.value)


def test_unknown_elements_and_bad_element_lists(elements: dict) -> None:
    text = "<Start Constraint>\n1. Vector 2 and Vector 9 are parallel.\n<End Constraint>"
    with pytest.raises(copa.ConstraintError, match="9") as e:
        copa.parse_constraints(text, elements)
    assert e.value.line == 2
    with pytest.raises(copa.ConstraintError):
        copa.parse_constraints(text, [{"id": "1", "kind": "vector", "tail": [0, 0]}])
    with pytest.raises(copa.ConstraintError):
        copa.solve(elements, 42)
