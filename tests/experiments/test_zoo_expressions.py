"""Hyperparameter expressions are data: the restricted parser refuses code and reads what the zoo
and this project ship."""

from __future__ import annotations

import pathlib

import pytest
import yaml
from softrigid.experiments.train import CONFIG_DIR, TrainError, _algo_kwargs, parse_set, train
from softrigid.experiments.zoo_expressions import ExpressionError, parse_expression

ESCAPES = [
    # the classic sandbox escape through a literal's class hierarchy
    "().__class__.__bases__[0].__subclasses__()",
    "__import__('os').system('touch /tmp/pwned')",
    "dict(a=open('/etc/passwd').read())",
    "dict(a=(lambda: 1)())",
    "dict(net_arch=[x for x in range(3)])",
    "dict(activation_fn=nn.Module.__subclasses__)",
    "dict(**{'a': 1})",
    "dict(a=1 + 1)",
    "dict(a=os.system)",
    "getattr(nn, 'ReLU')",
]


@pytest.mark.parametrize("text", ESCAPES)
def test_code_is_refused_with_the_key_named(text: str) -> None:
    with pytest.raises(ExpressionError, match="^policy_kwargs="):
        parse_expression(text, "policy_kwargs")
    assert not pathlib.Path("/tmp/pwned").exists()


def test_data_and_allowed_names_are_built() -> None:
    import torch

    got = parse_expression(
        "dict(log_std_init=-2.5, ortho_init=False, activation_fn=nn.ReLU,"
        " net_arch=dict(pi=[64, 64], vf=[64]), optimizer_class=th.optim.Adam,"
        " optimizer_kwargs=dict(eps=1e-5), squash=None, t=(1, 2), d={'a': 1})",
        "policy_kwargs",
    )
    assert got == {
        "log_std_init": -2.5,
        "ortho_init": False,
        "activation_fn": torch.nn.ReLU,
        "net_arch": {"pi": [64, 64], "vf": [64]},
        "optimizer_class": torch.optim.Adam,
        "optimizer_kwargs": {"eps": 1e-5},
        "squash": None,
        "t": (1, 2),
        "d": {"a": 1},
    }
    from stable_baselines3.common.sb2_compat.rmsprop_tf_like import RMSpropTFLike

    assert parse_expression("dict(optimizer_class=RMSpropTFLike)", "k") == {
        "optimizer_class": RMSpropTFLike
    }


def test_syntax_error_is_a_clear_refusal() -> None:
    with pytest.raises(ExpressionError, match=r"policy_kwargs='dict\(' is not a valid expression"):
        parse_expression("dict(", "policy_kwargs")


def _expression_strings(file: pathlib.Path) -> list[tuple[str, str]]:
    table = yaml.safe_load(file.read_text(encoding="utf-8")) or {}
    out = []
    for entry in table.values():
        if isinstance(entry, dict):
            for key in ("policy_kwargs", "replay_buffer_kwargs"):
                if isinstance(entry.get(key), str):
                    out.append((key, entry[key]))
    return out


def test_every_shipped_file_parses() -> None:
    files = sorted(CONFIG_DIR.glob("*.yml"))
    agents = sorted((CONFIG_DIR.parent / "agents").glob("*/config.yml"))
    assert files and agents
    seen = 0
    for file in files:
        for key, text in _expression_strings(file):
            assert isinstance(parse_expression(text, key), dict), (file, text)
            seen += 1
    for file in agents:
        config = yaml.safe_load(file.read_text(encoding="utf-8"))
        _algo_kwargs(config["resolved"]["algo_kwargs"])
        seen += 1
    assert seen >= 3


def test_rl_zoo3_own_files_parse() -> None:
    import rl_zoo3

    folder = pathlib.Path(rl_zoo3.__file__).parent / "hyperparams"
    strings = [ks for f in sorted(folder.glob("*.yml")) for ks in _expression_strings(f)]
    assert len(strings) > 30  # the zoo's ppo/sac/td3/tqc/a2c/... files
    for key, text in strings:
        assert isinstance(parse_expression(text, key), dict), text


def test_set_value_goes_through_the_same_parser() -> None:
    overrides = parse_set(["policy_kwargs=dict(a=__import__('os'))"])
    with pytest.raises(TrainError, match="policy_kwargs=.*the call"):
        _algo_kwargs(overrides)


def test_train_refuses_code_before_writing(tmp_path: pathlib.Path) -> None:
    hp = tmp_path / "evil.yml"
    hp.write_text("softrigid/Finger-v0:\n  policy_kwargs: \"dict(a=__import__('os').getcwd())\"\n")
    out = tmp_path / "run"
    with pytest.raises(TrainError, match="policy_kwargs="):
        train("softrigid/Finger-v0", "ppo", out=out, hyperparams=hp, progress=False)
    assert not out.exists()


@pytest.mark.parametrize("name", ["os.system", "this.nothing", "subprocess.run", "builtins.eval"])
def test_an_env_wrapper_outside_the_allowed_packages_is_refused_before_import(name):
    """Issue 20's probe: `env_wrapper: this.nothing` imported `this` (which prints) and
    `env_wrapper: os.system` called os.system with the env."""
    import sys

    from softrigid.experiments.train import _import

    module = name.rpartition(".")[0]
    was_imported = module in sys.modules
    with pytest.raises(TrainError, match=rf"env_wrapper '{name}' is not allowed"):
        _import(name)
    assert (module in sys.modules) == was_imported  # nothing was imported to refuse it


def test_allowed_wrappers_still_import():
    import gymnasium
    from softrigid.experiments.train import _import

    assert _import("gymnasium.wrappers.RescaleAction") is gymnasium.wrappers.RescaleAction
    _import("softrigid.experiments.rl_wrappers.ResidualAction")


@pytest.mark.parametrize(
    ("value", "expected"),
    [
        (True, True),
        (False, False),
        ("false", False),
        ("True", True),
        ({"norm_obs": False}, {"norm_obs": False}),
        ("dict(norm_obs=False, norm_reward=False)", {"norm_obs": False, "norm_reward": False}),
    ],
)
def test_normalize_is_read_as_data(value, expected):
    """Issue 20's probe: the zoo's string form of `normalize` was taken as True."""
    from softrigid.experiments.train import _normalize

    assert _normalize(value) == expected


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ('{"norm_obs": __import__("os")}', r"normalize=.*the call"),
        ("yes", r"normalize=.*not allowed|normalize='yes'"),
        (1, r"normalize=1: expected true/false"),
    ],
)
def test_normalize_refuses_what_is_not_a_bool_or_arguments(value, message):
    from softrigid.experiments.train import _normalize

    with pytest.raises(TrainError, match=message):
        _normalize(value)


def test_seeds_are_capped_before_a_list_is_made():
    """Issue 20's probe: --seeds 0-100000000 took 10 GB before anything was said."""
    from softrigid.experiments.checks import UsageError
    from softrigid.experiments.commands.train import MAX_SEEDS, parse_seeds

    with pytest.raises(UsageError, match=r"asks for 100,000,001 runs; at most 1000"):
        parse_seeds("0-100000000")
    assert len(parse_seeds(f"0-{MAX_SEEDS - 1}")) == MAX_SEEDS
