"""The shipped Foxglove layout: generated from cpmctl.foxglove.layout, and every message path it
plots names a channel the bridge publishes and a field of that channel's schema."""

from __future__ import annotations

import json
import re

import pytest

pytest.importorskip("foxglove")

from cpmctl.foxglove.channels import JSON_SCHEMAS, SCHEMAS  # noqa: E402
from cpmctl.foxglove.layout import LAYOUT_FILE, build  # noqa: E402


def test_shipped_layout_is_the_generated_one():
    assert LAYOUT_FILE.read_text() == build(), "regenerate: python -m cpmctl.foxglove.layout > " + str(LAYOUT_FILE)


def _strings(obj):
    if isinstance(obj, dict):
        for v in obj.values():
            yield from _strings(v)
    elif isinstance(obj, list):
        for v in obj:
            yield from _strings(v)
    elif isinstance(obj, str):
        yield obj


def test_every_plotted_path_is_a_published_field():
    layout = json.loads(LAYOUT_FILE.read_text())
    refs = [s for s in _strings(layout) if s.startswith("/")]
    assert len(refs) >= 12
    for ref in refs:
        m = re.fullmatch(r"(/[a-z_/]+?)(?:\.([a-z_0-9]+)(?:\[(\d)\])?)?", ref)
        assert m, ref
        topic, field, index = m.groups()
        assert topic in SCHEMAS, f"{ref}: no such channel"
        if field is not None:
            props = JSON_SCHEMAS[topic][1]["properties"]
            assert field in props, f"{ref}: {field!r} not in {sorted(props)}"
            if index is not None:
                assert int(index) < props[field]["maxItems"]
    panels = {m for m in re.findall(r'"panelType": "(\w+)"', LAYOUT_FILE.read_text())}
    assert panels == {"ThreeDee", "Plot", "Log"}


def test_print_layout_writes_the_shipped_file(capsys):
    from cpmctl.cli import main

    assert main(["foxglove", "--print-layout"]) == 0
    assert capsys.readouterr().out == LAYOUT_FILE.read_text()
