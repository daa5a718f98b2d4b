"""Issue 14: a catalogue is parsed once per content, not on every get_product call."""

import pytest

from torcreep.products import catalogue
from torcreep.products.catalogue import builtin_catalogue_path, get_product, load_catalogue


def _counting(monkeypatch, name):
    calls = []
    real = getattr(catalogue, name)

    def count(*args):
        calls.append(args)
        return real(*args)

    monkeypatch.setattr(catalogue, name, count)
    return calls


def test_builtin_catalogue_is_parsed_once(monkeypatch):
    catalogue._PARSED.clear()
    calls = _counting(monkeypatch, "_parse_text")
    first = get_product("FM-A")
    for _ in range(5):
        assert get_product("FM-A") == first
    assert len(calls) == 1
    cat = load_catalogue()
    cat.pop("FM-A")  # the caller's dict is its own: the cache keeps every product
    assert "FM-A" in load_catalogue()


def test_own_catalogue_is_parsed_again_when_it_changes(tmp_path, monkeypatch):
    calls = _counting(monkeypatch, "_parse_file")
    text = builtin_catalogue_path().read_text()
    own = tmp_path / "own.toml"
    own.write_text(text.replace('[products."FM-A"]', '[products."FM-A"]\ndensity = 900', 1))
    assert get_product("FM-A", own).density == 900.0
    assert get_product("FM-A", own).density == 900.0
    assert len(calls) == 1
    # same size, same modification time possible: the content decides
    own.write_text(text.replace('[products."FM-A"]', '[products."FM-A"]\ndensity = 800', 1))
    assert get_product("FM-A", own).density == 800.0
    assert len(calls) == 2
    own.write_text(text.replace('[products."FM-A"]', '[products."FM-A"]\ndensity = -1', 1))
    for _ in range(2):  # an error is not cached: said every time
        with pytest.raises(ValueError, match="key 'density' = -1 is outside"):
            get_product("FM-A", own)
    assert len(calls) == 4
    with pytest.raises(ValueError, match="does not exist"):
        get_product("FM-A", tmp_path / "missing.toml")
