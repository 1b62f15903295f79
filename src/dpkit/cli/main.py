"""The ``dpkit`` command line: one sub-command per pipeline stage.

Each sub-command lives in ``dpkit.cli.<name>`` and defines ``Config`` (a dataclass),
optionally ``POSITIONAL`` (the field collecting bare arguments), ``ALIASES``,
``base(argv)`` (preset defaults below the user's values) and ``run(cfg)``.
Errors caused by the input are printed as one line, exit code 2.
"""

from __future__ import annotations

import importlib
import sys

from dpkit.config import DpkitError, help_text, parse_args

COMMANDS = {
    "record": "run demonstrations (scripted expert or teleop) into a zarr store",
    "record-gym": "record a scripted expert in any gymnasium env into a zarr store",
    "info": "episodes, steps, keys and recording settings of a store",
    "score": "data-quality scores of stores (JSON + 4-panel figure)",
    "filter": "write a new store without the worst episodes",
    "train": "train a diffusion policy",
    "distill": "distill a trained policy to few denoising steps",
    "adapt": "wrap a policy into criticality-adaptive inference (steps and speed)",
    "eval": "closed-loop evaluation of policies",
    "report": "Markdown + HTML report comparing evaluation results",
    "quickstart": "the whole chain on a small default, end to end",
    "experiment": "run an experiment recipe (record -> train -> distill -> eval -> report)",
    "import": "import episodes from .npz folders or LeRobot datasets",
    "export": "export a store to another format",
}

USAGE = "usage: dpkit <command> [options]   (dpkit <command> --help for its options)"


def _print_help() -> None:
    print(USAGE)
    print()
    for name, text in COMMANDS.items():
        print(f"  {name:<11} {text}")


def _module(name: str):
    modname = "import_" if name == "import" else name.replace("-", "_")
    return importlib.import_module(f"dpkit.cli.{modname}")


def main(argv: list[str] | None = None) -> None:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help", "help"):
        import signal
        signal.signal(signal.SIGPIPE, signal.SIG_DFL)
        _print_help()
        sys.exit(0 if argv else 2)
    if argv[0] == "--version":
        from dpkit import __version__
        print(__version__)
        sys.exit(0)
    name, rest = argv[0], argv[1:]
    if name not in COMMANDS:
        print(f"dpkit: error: unknown command '{name}' (commands: {', '.join(COMMANDS)})", file=sys.stderr)
        sys.exit(2)
    try:
        mod = _module(name)
    except ModuleNotFoundError as exc:
        if exc.name and exc.name.startswith("dpkit.cli"):
            print(f"dpkit: error: command '{name}' is not available in this version", file=sys.stderr)
            sys.exit(2)
        raise
    if any(a in ("-h", "--help") for a in rest):
        import signal
        signal.signal(signal.SIGPIPE, signal.SIG_DFL)      # `dpkit x --help | head` is not an error
        print(f"usage: dpkit {name} {getattr(mod, 'USAGE', '[options]')}")
        doc = (mod.Config.__doc__ or "").strip()
        if doc:
            print(doc.splitlines()[0])
        print("\noptions (dotted names reach nested fields; --config FILE reads a YAML/JSON recipe):")
        print("\n".join(help_text(mod.Config)))
        sys.exit(0)
    try:
        base = mod.base(rest) if hasattr(mod, "base") else None
        cfg = parse_args(mod.Config, rest, positional=getattr(mod, "POSITIONAL", None),
                         aliases=getattr(mod, "ALIASES", None), base=base)
        code = mod.run(cfg)
    except DpkitError as exc:
        print(f"dpkit {name}: error: {exc}", file=sys.stderr)
        sys.exit(2)
    except KeyboardInterrupt:
        print(f"dpkit {name}: interrupted", file=sys.stderr)
        sys.exit(130)
    sys.exit(code or 0)
