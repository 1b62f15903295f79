"""The pipeline's steps in one table, for the command line and for experiment recipes.

Each entry names a ``dpkit`` sub-command: its one-line help and, for the steps a
recipe may hold (``record``, ``filter``, ``score``, ``train``, ``distill``,
``adapt``, ``eval``, ``report``), its config class, the library function that runs
it, how its config is built from a mapping, which of its fields name the outputs of
earlier steps, and what marks it done. ``dpkit.cli.<name>`` parses a command line
into the same config and calls the same function; :mod:`dpkit.experiment` builds
the config from a recipe step. References are ``"module:attribute"`` strings, so
reading the table imports nothing heavy.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass

from dpkit.config import DpkitError, from_dict


@dataclass(frozen=True)
class Step:
    help: str
    config: str = ""              # "module:Class" of the step's config
    run: str = ""                 # "module:function": run(config) -> result
    build: str = ""               # "module:function": build(mapping) -> config, where values depend on each other
    inputs: tuple[str, ...] = ()  # fields naming earlier steps' outputs (a path, or a list of paths)
    store: bool = False           # writes a zarr store (OUT/<name>.zarr) rather than a folder
    done: str = ""                # file under the output whose presence means the step is done
    progress: bool = True         # the config has a ``progress`` flag

    @property
    def in_recipes(self) -> bool:
        return bool(self.run)


STEPS: dict[str, Step] = {
    "record": Step("run demonstrations (scripted expert or teleop) into a zarr store",
                   "dpkit.record.recorder:RecordConfig", "dpkit.record.recorder:record",
                   build="dpkit.record.recorder:record_config", store=True),
    "record-gym": Step("record a scripted expert in any gymnasium env into a zarr store"),
    "info": Step("episodes, steps, keys and recording settings of a store"),
    "view": Step("replay a recorded demonstration to a video, its quality scores overlaid"),
    "score": Step("data-quality scores of stores (JSON + 4-panel figure)",
                  "dpkit.data.quality:ScoreConfig", "dpkit.data.quality:score_stores",
                  inputs=("data",), done="scores.json", progress=False),
    "filter": Step("write a new store without the worst episodes",
                   "dpkit.data.quality:FilterConfig", "dpkit.data.quality:filter_command",
                   inputs=("data",), store=True),
    "train": Step("train a diffusion policy",
                  "dpkit.policy.train_config:TrainConfig", "dpkit.policy.train:train",
                  build="dpkit.policy.train_config:train_config", inputs=("data",)),
    "distill": Step("distill a trained policy to few denoising steps",
                    "dpkit.distill.config:DistillConfig", "dpkit.distill.run:distill",
                    inputs=("teacher", "data"), done="policy/policy.json"),
    "adapt": Step("wrap a policy into criticality-adaptive inference (steps and speed)",
                  "dpkit.adapt.run:AdaptConfig", "dpkit.adapt.run:make_adaptive",
                  inputs=("policy", "data", "prober"), done="policy/policy.json", progress=False),
    "eval": Step("closed-loop evaluation of policies",
                 "dpkit.eval.config:EvalConfig", "dpkit.eval.evaluate:evaluate", inputs=("checkpoints",)),
    "export-policy": Step("export a diffusion policy's chunk at a fixed K as one ONNX graph (dpkit eval runs it)"),
    "serve": Step("serve a policy checkpoint over ZeroMQ (for eval --remote and other frameworks)"),
    "profile": Step("measure this machine's latency profile (a + b * NFE per call) for --latency profile"),
    "report": Step("Markdown + HTML report comparing evaluation results",
                   "dpkit.report.report:ReportConfig", "dpkit.report.report:write_report",
                   inputs=("results", "scores"), progress=False),
    "quickstart": Step("the whole chain on a small default, end to end"),
    "experiment": Step("run an experiment recipe (record -> train -> distill -> eval -> report)"),
    "import": Step("import episodes from .npz folders or LeRobot datasets"),
    "export": Step("export a store to another format"),
}

RECIPE_KINDS = tuple(name for name, step in STEPS.items() if step.in_recipes)


def resolve(ref: str):
    """The object a ``"module:attribute"`` reference names."""
    module, _, attr = ref.partition(":")
    return getattr(importlib.import_module(module), attr)


def step(kind: str) -> Step:
    if kind not in STEPS or not STEPS[kind].in_recipes:
        raise DpkitError(f"unknown step kind '{kind}' (known: {', '.join(RECIPE_KINDS)})")
    return STEPS[kind]


def build_config(kind: str, values: dict):
    """The config of step ``kind`` from a mapping, as ``dpkit <kind>`` would build it."""
    s = step(kind)
    if not s.progress:
        values = {k: v for k, v in values.items() if k != "progress"}
    if s.build:
        return resolve(s.build)(values)
    return from_dict(resolve(s.config), values)


def run_step(kind: str, cfg):
    """Run step ``kind`` on its config; returns what its library function returns."""
    return resolve(step(kind).run)(cfg)
