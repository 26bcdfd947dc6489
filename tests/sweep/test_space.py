"""Search-space files: every kind of dimension, and one-line errors for bad ones."""

from __future__ import annotations

import pytest

from adversarial.errors import ConfigError
from adversarial.sweep.space import Dimension, SearchSpace, load_space, parse_space


def test_kinds_types_and_fixed_values(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(
        "[sweep]\ntrials = 5\nsearch = 'random'\n"
        "[space]\n"
        "lr_defender = { log_range = [1e-4, 1e-2] }\n"
        "H_max = { range = [40, 80] }\n"
        "attacker_bias_spread = { range = [0, 3] }\n"
        "defender_hidden = { choice = [[8], [16, 16]] }\n"
        "semantics = { grid = ['exact', 'smooth'] }\n"
        "attackers = 2\n"
        "[space.weights]\nposition = { range = [0.5, 2.0] }\n")
    space = load_space(path)
    dims = {d.key: d for d in space.dimensions}
    assert dims["lr_defender"] == Dimension("lr_defender", "log_range", (1e-4, 1e-2))
    assert dims["H_max"].integer and dims["H_max"].values == (40, 80)
    assert not dims["attacker_bias_spread"].integer  # a float field with integer bounds
    assert dims["defender_hidden"].values == ("8", "16,16")
    assert dims["weight.position"].kind == "range" and not dims["weight.position"].integer
    assert space.fixed == {"attackers": "2"}
    assert space.settings == {"trials": 5, "search": "random"}
    space.check_weights(["position"])
    assert set(space.without(["H_max", "attackers"]).keys) == set(dims) - {"H_max"}
    assert "attackers" not in space.without(["attackers"]).fixed


def test_tune_domains():
    from ray import tune

    space = parse_space({"space": {"H": {"range": [10, 12]}, "lr_defender": {"log_range": [1e-3, 1e-2]},
                                   "semantics": {"grid": ["exact", "smooth"]}}})
    domains = space.to_tune()
    assert isinstance(domains["H"], tune.search.sample.Integer)
    assert {domains["H"].sample() for _ in range(50)} <= {10, 11, 12}  # bounds included
    assert 1e-3 <= domains["lr_defender"].sample() <= 1e-2
    assert domains["semantics"] == {"grid_search": ["exact", "smooth"]}


@pytest.mark.parametrize("table, needle", [
    ({"space": {"lr_defnder": {"range": [0.1, 0.2]}}}, "did you mean 'lr_defender'"),
    ({"space": {"H": {"range": [12, 10]}}}, "expected low < high"),
    ({"space": {"lr_defender": {"log_range": [0, 1]}}}, "expected low > 0"),
    ({"space": {"H": {"range": [1, 2, 3]}}}, "expected [low, high]"),
    ({"space": {"H": {"uniform": [1, 2]}}}, "expected one of"),
    ({"space": {"H": {"choice": [10, "long"]}}}, "H = 'long'"),
    ({"space": {"semantics": {"range": ["a", "b"]}}}, "not a number"),
    ({"space": {"H": {"choice": []}}}, "non-empty list"),
    ({"space": {"weights": {"position": {"range": [-1, 1]}}}}, "weight.position = -1"),
    ({"sweep": {"trails": 3}}, "did you mean 'trials'"),
    ({"sweep": {"trials": "many"}}, "expected int"),
    ({"spaces": {}}, "unknown table or key 'spaces'"),
])
def test_bad_spaces(table, needle):
    with pytest.raises(ConfigError) as info:
        parse_space(table, "s.toml")
    assert needle in str(info.value) and str(info.value).startswith("s.toml: ")
    assert "\n" not in str(info.value)


def test_unknown_requirement_weight():
    space = parse_space({"space": {"weights": {"positon": 2.0}}})
    with pytest.raises(ConfigError, match=r"no such requirement \(did you mean 'position'\?\); requirements: "):
        space.check_weights(["position"])


def test_missing_and_invalid_files(tmp_path):
    with pytest.raises(ConfigError, match="search space not found"):
        load_space(tmp_path / "none.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[space\n")
    with pytest.raises(ConfigError, match="invalid TOML"):
        load_space(bad)


def test_empty_space_is_allowed():
    assert parse_space({}) == SearchSpace()
