"""The ``dpkit`` command line: one sub-command per pipeline stage.

Each sub-command lives in ``dpkit.cli.<name>`` and defines ``Config`` (a dataclass),
optionally ``POSITIONAL`` (the field collecting bare arguments), ``ALIASES``,
``base(argv)`` (preset defaults below the user's values), ``build(mapping)`` (the
config from the parsed values, where they depend on each other) and ``run(cfg)``.
Every failure is printed as one line on stderr, exit code 2 (``--debug``, anywhere on
the line, shows the traceback instead); Ctrl-C says what was kept, exit code 130; a
closed output pipe (``dpkit info STORE | head -1``) ends the command quietly.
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
        print(f"  {name:<13} {text}")


def _module(name: str):
    modname = "import_" if name == "import" else name.replace("-", "_")
    return importlib.import_module(f"dpkit.cli.{modname}")


# How to go on after Ctrl-C, where a command can (the rest: run it again).
_RESUME_HINT = {"train": "continue with --resume OUT_DIR",
                "eval": "run the same command again to continue",
                "experiment": "run the same command again: finished steps are skipped",
                "quickstart": "run the same command again to continue"}


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else ""


def _silence_stdout() -> None:
    """After a closed pipe: point stdout at /dev/null, so the flush at exit is quiet."""
    import os
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):    # no real file descriptor (captured)
        pass


def main(argv: list[str] | None = None) -> None:
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv                     # a global flag, anywhere on the line
    argv = [a for a in argv if a != "--debug"]
    try:
        _main(argv, debug)
    except BrokenPipeError:                       # `dpkit info STORE | head -1`: the reader left
        _silence_stdout()
        sys.exit(141)                             # 128 + SIGPIPE, as for other Unix tools


def _main(argv: list[str], debug: bool) -> None:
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
        if debug:
            raise
        print(f"dpkit {name}: error: missing module '{exc.name}' (run with --debug for the traceback)",
              file=sys.stderr)
        sys.exit(2)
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
        sys.stdout.flush()                        # a closed pipe shows here, not at exit
    except BrokenPipeError:
        raise
    except DpkitError as exc:
        if debug:
            raise
        print(f"dpkit {name}: error: {exc}", file=sys.stderr)
        sys.exit(2)
    except KeyboardInterrupt:
        if debug:
            raise
        hint = _RESUME_HINT.get(name, "run the command again for the rest")
        print(f"dpkit {name}: interrupted; finished work is kept ({hint})", file=sys.stderr)
        sys.exit(130)
    except Exception as exc:                      # a bug or an unforeseen input: still one line
        if debug:
            raise
        print(f"dpkit {name}: error: {type(exc).__name__}: {_first_line(exc)} "
              f"(run with --debug for the traceback)", file=sys.stderr)
        sys.exit(2)
    sys.exit(code or 0)
