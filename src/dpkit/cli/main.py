"""The ``dpkit`` command line: one sub-command per pipeline stage.

Each sub-command lives in ``dpkit.cli.<name>`` and defines ``Config`` (a dataclass),
optionally ``POSITIONAL`` (the field collecting bare arguments), ``ALIASES``,
``base(argv)`` (preset defaults below the user's values), ``build(mapping)`` (the
config from the parsed values, where they depend on each other) and ``run(cfg)``.
Errors caused by the input are printed as one line, exit code 2.
"""

from __future__ import annotations

import importlib
import sys

from dpkit.config import DpkitError, help_text, parse_args
from dpkit.steps import STEPS

COMMANDS = {name: step.help for name, step in STEPS.items()}     # the table of dpkit.steps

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
        for alias, field in (getattr(mod, "ALIASES", None) or {}).items():
            print(f"  --{alias:<28} same as --{field}")
        sys.exit(0)
    try:
        base = mod.base(rest) if hasattr(mod, "base") else None
        cfg = parse_args(mod.Config, rest, positional=getattr(mod, "POSITIONAL", None),
                         aliases=getattr(mod, "ALIASES", None), base=base, build=getattr(mod, "build", None))
        code = mod.run(cfg)
    except DpkitError as exc:
        print(f"dpkit {name}: error: {exc}", file=sys.stderr)
        sys.exit(2)
    except KeyboardInterrupt:
        print(f"dpkit {name}: interrupted", file=sys.stderr)
        sys.exit(130)
    sys.exit(code or 0)
