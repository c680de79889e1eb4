"""YAML loading with positions."""

from __future__ import annotations

import pytest

from skills import yamlsource


class TestLoads:
    def test_positions(self):
        """Mappings, keys' values and list items know their line and column."""
        data = yamlsource.loads("a: 1\nb:\n  - x\n  - {c: 2}\n", "t.yaml")
        assert data == {"a": 1, "b": ["x", {"c": 2}]}
        assert str(data.where_of("a")) == "t.yaml:1:4"
        assert str(data["b"].where_of(1)) == "t.yaml:4:5"
        assert str(data["b"][1].where) == "t.yaml:4:5"

    def test_syntax_error(self):
        """A syntax error names file, line and column."""
        with pytest.raises(yamlsource.SourceError, match=r"^t.yaml:2:\d+: invalid YAML"):
            yamlsource.loads("a: [1\nb: 2\n", "t.yaml")

    def test_duplicate_key(self):
        """A repeated key is an error, not a silent overwrite."""
        with pytest.raises(yamlsource.SourceError, match=r"t.yaml:2:1: duplicate key 'a'"):
            yamlsource.loads("a: 1\na: 2\n", "t.yaml")

    def test_missing_file(self, tmp_path):
        """A missing file is a SourceError naming the file."""
        with pytest.raises(yamlsource.SourceError, match="cannot read file"):
            yamlsource.load(tmp_path / "nope.yaml")
