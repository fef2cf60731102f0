"""The visual stage's index (visual.json) is checked before it is trusted (issue 18)."""

from __future__ import annotations

from pathlib import Path

import pytest

from letvic.suite.visual import _parse_index


def test_index_is_checked_field_by_field():
    assert _parse_index({"pngs": ["a.png", "b.png"], "gif": None}) == ([Path("a.png"), Path("b.png")], None)
    assert _parse_index({"pngs": [], "gif": "t.gif"}) == ([], Path("t.gif"))
    for bad, named in (({"pngs": "a.png", "gif": None}, "pngs"), ({"pngs": [1], "gif": None}, "pngs"),
                       ({"pngs": []}, "gif"), ({"pngs": [], "gif": 3}, "gif"), ([], "JSON object")):
        with pytest.raises(ValueError, match=named):
            _parse_index(bad)
