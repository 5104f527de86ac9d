"""Config loading: errors name the file and the key; overrides parse as YAML."""

import pytest
from pydantic import ValidationError

from graspexp import config
from graspexp.errors import ConfigError


class Inner(config.Frozen):
    successes: int = 10
    rate: float = 0.5


class Outer(config.Frozen):
    name: str
    trials: Inner = Inner()


def write(tmp_path, text):
    p = tmp_path / "c.yaml"
    p.write_text(text)
    return p


def test_load_and_override(tmp_path):
    p = write(tmp_path, "name: pan\ntrials: {successes: 3}\n")
    cfg = config.load(Outer, p, ["trials.rate=0.25", "name=knife"])
    assert cfg == Outer(name="knife", trials=Inner(successes=3, rate=0.25))
    with pytest.raises(ValidationError):
        cfg.name = "x"  # frozen


@pytest.mark.parametrize(
    ("text", "overrides", "needle"),
    [
        ("name: [unclosed\n", [], "malformed YAML"),
        ("- a\n- b\n", [], "expected a mapping"),
        ("name: pan\ntrails: {}\n", [], "trails"),
        ("name: pan\n", ["trials.successes=many"], "trials.successes"),
        ("name: pan\n", ["trials.successes"], "expected KEY=VALUE"),
        ("name: pan\n", ["name.first=1"], "'name' is not a section"),
        ("{}\n", [], "name"),
    ],
)
def test_errors_name_file_and_key(tmp_path, text, overrides, needle):
    p = write(tmp_path, text)
    with pytest.raises(ConfigError) as exc:
        config.load(Outer, p, overrides)
    assert needle in str(exc.value)
    assert "\n" not in str(exc.value)


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        config.load(Outer, tmp_path / "nope.yaml")


def test_override_values_are_yaml():
    assert config.parse_override("a.b=[1, 2]") == (["a", "b"], [1, 2])
    assert config.parse_override("a=true") == (["a"], True)
    assert config.parse_override("a=0.001") == (["a"], 0.001)
    assert config.parse_override("a=pan") == (["a"], "pan")
