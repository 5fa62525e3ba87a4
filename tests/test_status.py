"""The status and verdict codes carry their words, and every table of them is read from the members."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from trustuav.engine._status import Status, Verdict, _Code

ENUMS = [Status, Verdict]
DOCS = Path(__file__).resolve().parents[1] / "docs" / "sweeps.md"


def test_codes_keep_their_integers():
    # stored in NetCDF files and compared with integers in the kernels: never renumbered
    assert [int(e) for e in Status] == list(range(10))
    assert [int(e) for e in Verdict] == list(range(6))
    assert Verdict(4) is Verdict.NOT_HURWITZ and Status.STEP_LIMIT == 7
    assert isinstance(Verdict.DIVERGED, int) and np.asarray(Status.USER_BOUND).dtype.kind == "i"


@pytest.mark.parametrize("enum", ENUMS, ids=lambda e: e.__name__)
def test_every_member_has_its_own_words(enum):
    for e in enum:
        assert e.key == e.name.lower()
        assert isinstance(e.label, str) and e.label.strip() and e.label == e.label.lower(), e
        assert isinstance(e.text, str) and e.text.strip() and e.text == e.text.strip(), e
        # the separators of CF flag_meanings (space) and of flag_descriptions ("; ")
        assert " " not in e.key and "; " not in e.text, e
    for words in ("key", "label", "text"):
        got = [getattr(e, words) for e in enum]
        assert len(set(got)) == len(got), f"{enum.__name__}: two members share a {words}"


def test_a_member_without_words_cannot_be_declared():
    with pytest.raises(TypeError):

        class Bare(_Code):
            A = 0

    with pytest.raises(TypeError):

        class Half(_Code):
            A = 0, "a"


def test_the_docs_table_is_the_members_words():
    rows = re.findall(r"^\| (\d+) \| (\w+) \| (.+) \|$", DOCS.read_text(encoding="utf-8"), re.M)
    from trustuav.certify.switch import CertCode

    assert rows == [(str(int(e)), e.key, e.text) for e in (*Verdict, *CertCode)]
