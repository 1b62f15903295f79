"""``dpkit experiment RECIPE``: a whole experiment (record -> train -> distill -> eval -> report)
from one recipe file, at a named size. Step kinds (the table of :mod:`dpkit.steps`):
record, filter, score, train, distill, adapt, eval, report — each takes the options
of the ``dpkit`` command of that name.

A recipe is YAML::

    name: table-5.4
    sizes:
      small: {demos: 199, train_steps: 15000, episodes: 500}
      full:  {demos: 199, train_steps: 200000, episodes: 1000}
    steps:
      - record: {name: smooth, expert: smooth, episodes: "${demos}"}
      - train:  {name: teacher, data: smooth, train: {steps: "${train_steps}"}}
      - distill: {name: pd, teacher: teacher, config: distill-progressive.yaml}
      - eval:   {name: k2, checkpoints: [teacher, pd/steps-2], steps: [2], episodes: "${episodes}"}
      - report: {name: report, results: [k2]}

``${var}`` is replaced by the size's value (text substitution, then the value is
read as YAML: nothing is executed). Names refer to earlier steps' outputs under
``--out``; a step whose output exists is skipped, so an interrupted experiment
goes on where it stopped. ``config:`` in a step merges a recipe file (relative to
the experiment file) below the step's own keys. At the end ``OUT/results.json``
gathers what the evaluation steps measured (:mod:`dpkit.results`); ``--publish
benchmarks/results`` copies it there.
"""

from __future__ import annotations

import json
import re
import time
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from dpkit import steps
from dpkit.config import DpkitError, coerce, load_recipe, merge, save_config
from dpkit.results import write_results

_VAR = re.compile(r"\$\{([A-Za-z_][A-Za-z0-9_]*)\}")


@dataclass
class ExperimentConfig:
    """Run an experiment recipe (record -> train -> distill -> eval -> report)."""

    recipe: str = ""
    size: str = "small"
    out: str = ""
    progress: bool = True
    only: str = ""            # run just the step of this name (the outputs it reads must exist)
    until: str = ""           # run every step up to and including this one
    dry_run: bool = False     # build and check every step's config, run nothing
    publish: str = ""         # a folder (benchmarks/results): copy OUT/results.json there as <name>-<size>.json
    set: list[str] = field(default_factory=list)   # KEY=VALUE: override a variable of the size (--set seed=1);
                                                   # the published file is then <name>-<size>-<key><value>.json

    def validate(self) -> None:
        if not self.recipe:
            raise DpkitError("experiment needs a recipe file")


def substitute(value, variables: dict):
    if isinstance(value, dict):
        return {k: substitute(v, variables) for k, v in value.items()}
    if isinstance(value, list):
        return [substitute(v, variables) for v in value]
    if isinstance(value, str) and "${" in value:
        def repl(m):
            if m.group(1) not in variables:
                raise DpkitError(f"recipe uses ${{{m.group(1)}}}, which the size does not define")
            return str(variables[m.group(1)])
        text = _VAR.sub(repl, value)
        return yaml.safe_load(text) if _VAR.fullmatch(value) else text
    return value


class Runner:
    def __init__(self, cfg: ExperimentConfig):
        self.cfg = cfg
        self.path = Path(cfg.recipe)
        doc = load_recipe(self.path)
        sizes = doc.get("sizes", {})
        if cfg.size not in sizes:
            raise DpkitError(f"recipe {self.path} has no size '{cfg.size}' (sizes: {', '.join(sizes) or 'none'})")
        self.vars = dict(sizes[cfg.size] or {})
        self.overrides = {}
        for item in cfg.set:
            key, eq, text = str(item).partition("=")
            if not eq or key not in self.vars:
                raise DpkitError(f"--set {item}: expected KEY=VALUE with KEY a variable of size '{cfg.size}' "
                                 f"(variables: {', '.join(self.vars) or 'none'})")
            self.overrides[key] = yaml.safe_load(text)
        self.vars.update(self.overrides)
        self.steps = substitute(doc.get("steps", []), self.vars)
        self.name = doc.get("name", self.path.stem)
        self.out = Path(cfg.out or f"runs/{self.name}-{cfg.size}")
        self.outputs: dict[str, Path] = {}
        parsed = [self._parse(item) for item in self.steps]
        self.names = [name for _, name, _ in parsed]      # a step is referred to, and writes, by its name
        self.kinds = {name: kind for kind, name, _ in parsed}
        for name in self.names:
            if self.names.count(name) > 1:
                raise DpkitError(f"recipe {self.path}: two steps are named '{name}' (names must be unique: "
                                 "each names its output folder)")

    def ref(self, name: str) -> str:
        """An earlier step's output (``name``, ``name/sub``, ``name@K``) or a plain path."""
        name, at, k = str(name).partition("@")
        if at:
            return self.ref(name) + "@" + k
        head, _, tail = str(name).partition("/")
        if head in self.outputs:
            p = self.outputs[head]
            return str(p / tail) if tail else str(p)
        return str(name)

    def step_config(self, body: dict) -> dict:
        body = dict(body)
        if "config" in body:
            body = merge(load_recipe(self.path.parent / body.pop("config")), body)
        body.pop("name", None)
        body.setdefault("progress", self.cfg.progress)
        return body

    def run(self) -> dict:
        if self.cfg.dry_run:
            return self.check()
        self.out.mkdir(parents=True, exist_ok=True)
        save_config(self.cfg, self.out / "experiment_config.yaml")
        (self.out / "recipe.yaml").write_text(yaml.safe_dump({"size": self.cfg.size, "vars": self.vars,
                                                              "steps": self.steps}, sort_keys=False))
        log = {"experiment": self.name, "size": self.cfg.size, "steps": []}
        if self.cfg.only or self.cfg.until:
            for flag, want in (("only", self.cfg.only), ("until", self.cfg.until)):
                if want and want not in self.names:
                    raise DpkitError(f"--{flag} {want}: no step of that name in {self.cfg.recipe} "
                                     f"(steps: {', '.join(self.names)})")
        for item in self.steps:
            kind, name, body = self._parse(item)
            if self.cfg.only and name != self.cfg.only:      # not run, but later steps may read its output
                self.outputs[name] = self._output(kind, name)
                continue
            t0 = time.perf_counter()
            done = self._run_step(kind, name, self.step_config(body))
            log["steps"].append({"kind": kind, "name": name, "seconds": time.perf_counter() - t0,
                                 "skipped": done, "output": str(self.outputs[name])})
            (self.out / "experiment_log.json").write_text(json.dumps(log, indent=1))
            if name in (self.cfg.only, self.cfg.until):
                break
        evals = {n: out for n, out in self.outputs.items() if self.kinds[n] == "eval"}
        stem = "-".join([self.name, self.cfg.size] + [f"{k}{v}" for k, v in self.overrides.items()])
        scores = {n: out for n, out in self.outputs.items() if self.kinds[n] == "score"}
        path = write_results(self.out, self.name, self.cfg.size, self.vars, log, evals, self.cfg.publish, stem,
                             scores)
        print(f"results: {path}" + (f" (published to {self.cfg.publish})" if self.cfg.publish else ""))
        return log

    @staticmethod
    def _parse(item: dict) -> tuple[str, str, dict]:
        """A recipe step as (kind, name, body); one-line error on a malformed one."""
        if not isinstance(item, dict) or len(item) != 1 or next(iter(item)) not in steps.RECIPE_KINDS:
            raise DpkitError(f"each recipe step is one of {', '.join(steps.RECIPE_KINDS)}: got {item!r}")
        kind, body = next(iter(item.items()))
        return kind, body.get("name", kind), body

    def _output(self, kind: str, name: str) -> Path:
        """Where a step writes: OUT/<name>.zarr for a store, OUT/<name>/ for the rest."""
        return self.out / (f"{name}.zarr" if steps.step(kind).store else name)

    def build(self, kind: str, body: dict, out: Path):
        """The step's config object, as ``dpkit <kind>`` would build it (one-line error
        on a bad one); the step's own output and earlier steps' names are resolved."""
        values = {**body, "out": str(out)}
        for key in steps.step(kind).inputs:
            if isinstance(values.get(key), list):
                values[key] = [self.ref(v) for v in values[key]]
            elif values.get(key):
                values[key] = self.ref(values[key])
        return steps.build_config(kind, values)

    def check(self) -> dict:
        """Build every step's config as the run would (one-line error on the first bad one);
        nothing is written."""
        log = {"experiment": self.name, "size": self.cfg.size, "dry_run": True, "steps": []}
        for item in self.steps:
            kind, name, body = self._parse(item)
            out = self._output(kind, name)
            cfg = self.build(kind, self.step_config(body), out)
            self.outputs[name] = out
            log["steps"].append({"kind": kind, "name": name, "seconds": 0.0, "skipped": True, "output": str(out),
                                 "config": cfg})
            print(f"{kind:<8} {name:<16} ok  -> {out}")
        return log

    def _run_step(self, kind: str, name: str, body: dict) -> bool:
        """Run one step; True when it was skipped because its output exists."""
        print(f"\n== {self.name} [{self.cfg.size}]: {kind} {name}", flush=True)
        out = self.outputs[name] = self._output(kind, name)
        if kind == "train":
            n_steps = int(body.get("train", {}).get("steps", 0) or 0)
            seeds = coerce(tuple[int, ...], body.get("seeds", ()), "seeds")
            runs = [out / f"seed-{s}" for s in seeds] or [out]          # --seeds: OUT/seed-<s>/
            if all(_trained(run, n_steps) for run in runs):
                return True
            if any((run / "train_state" / "state.json").exists() for run in runs):
                body = {**body, "resume": str(out)}
        done = steps.step(kind).done
        if (done and (out / done).exists()) or (steps.step(kind).store and out.exists()):
            return True
        if kind in _REPLACES_OWN and out.exists() and "resume" not in body:
            body = {**body, "overwrite": True}    # its own unfinished (or, for report, earlier) output
        cfg = self.build(kind, body, out)
        result = steps.run_step(kind, cfg)       # eval resumes by itself
        if kind == "report":
            print(f"report: {result['html']}")
        return False


# Steps whose command refuses an existing output without --overwrite (dpkit.outputs); the
# experiment's own are replaced (only if dpkit wrote them as the same kind).
_REPLACES_OWN = ("train", "distill", "adapt", "score", "report")


def _trained(run: Path, steps: int) -> bool:
    meta_path = run / "policy" / "policy.json"
    return meta_path.exists() and json.loads(meta_path.read_text()).get("step", 0) >= steps


def run_experiment(cfg: ExperimentConfig) -> dict:
    cfg.validate()
    return Runner(cfg).run()
