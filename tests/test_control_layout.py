"""The index layouts of the controller's flat vectors (drone_nav.control.layout) and their import-time guard."""

from __future__ import annotations

import pytest

from drone_nav.control import layout as L


def test_enumerate_numbers_fields_in_order() -> None:
    assert L._enumerate("a", "b", "c") == {"a": 0, "b": 1, "c": 2}
    assert L._enumerate() == {}


def test_field_lists_match_the_constants_and_sizes() -> None:
    for fields, size in ((L.ROTOR_FIELDS, L.ROTOR_SIZE), (L.CTRL_FIELDS, L.CTRL_SIZE), (L.STATE_FIELDS, L.STATE_SIZE)):
        assert sorted(fields.values()) == list(range(size))
    assert L.ROTOR_FIELDS["kf"] == L.R_KF and L.ROTOR_FIELDS["r1x"] == L.R_HUB and L.ROTOR_FIELDS["spin1"] == L.R_SPIN
    assert L.CTRL_FIELDS["mass"] == L.C_MASS and L.CTRL_FIELDS["attitude_reserve"] == L.C_ATT_RESERVE
    assert L.STATE_FIELDS["w1"] == L.S_W and L.STATE_FIELDS["wsp1"] == L.S_WSP
    L._check()  # the guard passes on the shipped layout


@pytest.mark.parametrize(("name", "wrong"), [("R_KF", 99), ("C_MASS", 0), ("S_MY", 1), ("R_SPIN", 3),
                                             ("C_ATT_RESERVE", 2), ("S_WSP", 0)])
def test_the_guard_catches_a_wrong_index(monkeypatch: pytest.MonkeyPatch, name: str, wrong: int) -> None:
    monkeypatch.setattr(L, name, wrong)
    with pytest.raises(AssertionError, match=r"layout index of '.*' is "):
        L._check()
