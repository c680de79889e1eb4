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


class TestBoundedRead:
    def test_a_device_is_refused_without_reading(self, tmp_path):
        """A symlink to /dev/zero is refused before any byte is read (it would never end)."""
        link = tmp_path / "zero.yaml"
        link.symlink_to("/dev/zero")
        with pytest.raises(yamlsource.SourceError, match=r"zero.yaml: expected a file, found a device"):
            yamlsource.load(link)

    def test_a_directory_says_it_is_one(self, tmp_path):
        with pytest.raises(yamlsource.SourceError, match="expected a file, found a directory"):
            yamlsource.load(tmp_path)

    def test_a_file_over_the_limit(self, tmp_path):
        """At most ``limit`` bytes are read; a larger file is refused, naming it."""
        path = tmp_path / "big.yaml"
        path.write_bytes(b"a: 1\n" * 100)
        assert yamlsource.read_bytes(path, limit=500) == b"a: 1\n" * 100
        with pytest.raises(yamlsource.SourceError, match="big.yaml: expected a file of at most"):
            yamlsource.read_bytes(path, limit=499)

    def test_not_utf8_names_line_and_column(self, tmp_path):
        path = tmp_path / "latin.yaml"
        path.write_bytes(b"a: 1\nname: caf\xe9\n")
        with pytest.raises(yamlsource.SourceError, match=r"latin.yaml:2:10: expected UTF-8 text, found byte 0xe9"):
            yamlsource.load(path)


class TestDocumentLimits:
    BOMB = "".join(f"{c}: &{c} [{', '.join(['*' + chr(ord(c) - 1)] * 9) if c > 'a' else ', '.join(['x'] * 9)}]\n"
                   for c in "abcdefghi")

    def test_the_nine_line_alias_bomb_fails_at_once(self):
        """9^9 values once expanded: refused while measuring, each node counted once (milliseconds)."""
        with pytest.raises(yamlsource.SourceError, match=r"t.yaml:\d+:\d+: expected at most 200000 values"):
            yamlsource.loads(self.BOMB, "t.yaml")

    def test_a_few_aliases_still_work(self):
        data = yamlsource.loads("a: &p [1, 2]\nb: *p\n", "t.yaml")
        assert data == {"a": [1, 2], "b": [1, 2]}

    @pytest.mark.parametrize(("text", "message"), [
        ("a: &x [*x]\n", "recursive aliases"),
        ("a: " + "[" * 100 + "]" * 100 + "\n", "nested at most 64 deep"),
        ("a: " + "9" * 5000 + "\n", "cannot read this value"),
        ("? [1]\n: 2\n", "expected a plain key"),
        ("a: 2001-13-45\n", "cannot read this value"),
        ("a: \"\x07\"\n", "control character"),
    ])
    def test_what_yaml_cannot_construct_has_a_position(self, text, message):
        with pytest.raises(yamlsource.SourceError, match=rf"^t.yaml:1:\d+: .*{message}"):
            yamlsource.loads(text, "t.yaml")

    def test_yaml_1_2_numbers(self):
        """Exponents without a dot or a sign are numbers (YAML 1.1 reads them as strings); codes stay text."""
        assert yamlsource.loads("a: [2e-2, 1E5, 1.5e3, 020812]\n") == {"a": [0.02, 100000.0, 1500.0, "020812"]}


class TestNumbers:
    @pytest.mark.parametrize("text", [".nan", ".inf", "-.inf", "4" * 400])
    def test_field_and_vector_refuse_what_is_not_a_finite_number(self, text):
        data = yamlsource.loads(f"x: {text}\nv: [1, {text}, 3]\n", "t.yaml")
        with pytest.raises(yamlsource.SourceError, match=r"t.yaml:1:4: key 'x': expected a finite number"):
            yamlsource.field(data, "x", float)
        with pytest.raises(yamlsource.SourceError, match=r"t.yaml:2:4: key 'v': expected a list of 3 numbers"):
            yamlsource.vector(data, "v", 3)
