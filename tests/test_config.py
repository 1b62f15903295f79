from dataclasses import dataclass, field

import pytest

from dpkit.config import DpkitError, coerce, from_dict, load_recipe, parse_args, save_config, to_dict


@dataclass
class Inner:
    rate: float = 20.0
    modes: tuple[str, ...] = ("state",)


@dataclass
class Outer:
    name: str = "x"
    count: int = 3
    flag: bool = False
    maybe: float | None = None
    inner: Inner = field(default_factory=Inner)
    paths: list[str] = field(default_factory=list)


def test_defaults_and_dotted_overrides():
    cfg = parse_args(Outer, ["--count", "5", "--inner.rate=10", "--inner.modes", "state,rgb", "--flag"])
    assert cfg.count == 5 and cfg.inner.rate == 10.0 and cfg.flag is True
    assert cfg.inner.modes == ("state", "rgb")


def test_positional_list_and_none():
    cfg = parse_args(Outer, ["a.zarr", "b.zarr", "--maybe", "none"], positional="paths")
    assert cfg.paths == ["a.zarr", "b.zarr"] and cfg.maybe is None


def test_unknown_key_is_one_line_error():
    with pytest.raises(DpkitError, match="unknown config key 'inner.bogus'"):
        parse_args(Outer, ["--inner.bogus", "1"])
    with pytest.raises(DpkitError, match="expected an integer"):
        parse_args(Outer, ["--count", "many"])


def test_recipe_then_cli_precedence(tmp_path):
    recipe = tmp_path / "r.yaml"
    recipe.write_text("count: 7\ninner:\n  rate: 5\n")
    cfg = parse_args(Outer, ["--config", str(recipe), "--inner.rate", "6"], base={"name": "base"})
    assert (cfg.count, cfg.inner.rate, cfg.name) == (7, 6.0, "base")


def test_recipe_is_never_executed(tmp_path):
    recipe = tmp_path / "evil.yaml"
    recipe.write_text("name: !!python/object/apply:os.system ['echo pwned']\n")
    with pytest.raises(DpkitError, match="cannot parse recipe"):
        load_recipe(recipe)


def test_round_trip(tmp_path):
    cfg = parse_args(Outer, ["--inner.modes", "rgb,seg"])
    path = save_config(cfg, tmp_path / "c.yaml")
    again = from_dict(Outer, load_recipe(path))
    assert to_dict(again) == to_dict(cfg)


def test_coerce_tuple_length():
    with pytest.raises(DpkitError, match="expected 2 values"):
        coerce(tuple[float, float], "1,2,3", "target")
