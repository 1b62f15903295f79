"""One table of steps (dpkit.steps) for the command line and the recipes."""

import importlib

import pytest

from dpkit import steps
from dpkit.cli.main import COMMANDS
from dpkit.config import DpkitError, parse_args, to_dict
from dpkit.record.recorder import RecordConfig


def test_every_command_is_a_step_and_every_recipe_step_a_command():
    assert list(COMMANDS) == list(steps.STEPS)
    assert steps.RECIPE_KINDS == ("record", "score", "filter", "train", "distill", "adapt", "eval", "report")


@pytest.mark.parametrize("kind", steps.RECIPE_KINDS)
def test_cli_and_recipes_build_the_same_config_and_call_the_same_function(kind):
    step = steps.STEPS[kind]
    cli = importlib.import_module(f"dpkit.cli.{kind}")
    assert cli.Config is steps.resolve(step.config)
    assert callable(steps.resolve(step.run))
    if step.build:
        assert cli.build is steps.resolve(step.build)
    for field in step.inputs:
        assert field in cli.Config.__dataclass_fields__, (kind, field)
    assert ("progress" in cli.Config.__dataclass_fields__) == step.progress


def test_train_step_takes_the_aliases_and_the_preset():
    cfg = steps.build_config("train", {"data": "d.zarr", "out": "o", "obs": ["rgb"], "preset": "chi2023",
                                       "train": {"steps": 7}})
    assert cfg.policy.obs == ("rgb",) and cfg.policy.preset == "chi2023"
    assert cfg.policy.unet.down_dims == (256, 512, 1024) and cfg.train.steps == 7
    tiny = steps.build_config("train", {"data": "d.zarr", "out": "o"})
    assert tiny.policy.unet.down_dims == (32, 64, 128) and tiny.train.lr == 1e-3
    with pytest.raises(DpkitError, match="unknown step kind"):
        steps.build_config("info", {})


def test_recipe_time_critical_variant_sets_the_env_like_the_cli():
    # a recipe's `variant: time-critical` once left the push env's defaults in place
    from dpkit.cli import record as cli_record
    cfg = steps.build_config("record", {"out": "x.zarr", "variant": "time-critical", "episodes": 3})
    assert (cfg.expert, cfg.env.time_limit_s, cfg.env.action_mode) == ("fast", 5.0, "joints")
    cli = parse_args(RecordConfig, ["--out", "x.zarr", "--variant", "time-critical", "--episodes", "3"],
                     build=cli_record.build)
    assert to_dict(cli) == to_dict(cfg)
    mine = steps.build_config("record", {"out": "x.zarr", "variant": "time-critical",
                                         "env": {"action_mode": "ee_rel"}})
    assert (mine.expert, mine.env.time_limit_s, mine.env.action_mode) == ("fast", 5.0, "ee_rel")
    push = steps.build_config("record", {"out": "x.zarr"})
    assert push.env.time_limit_s != 5.0 and push.expert == "smooth"
