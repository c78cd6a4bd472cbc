"""The ``stagectl`` command line.

Each sub-command lives in its own module under :mod:`stagectl.cli` and exposes
``register(subparsers)``, which adds its parser and sets ``func`` (a callable taking
the parsed arguments and returning the exit status).  Add a module name to
:data:`COMMAND_MODULES` to add a command.

Bad input (a :class:`~stagectl.errors.StagectlInputError`, or an argparse error)
ends with a one-line message on stderr and exit status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from ..errors import StagectlInputError

__all__ = ["main", "build_parser", "COMMAND_MODULES", "numerical_failures"]

#: Modules providing sub-commands, in help order.
COMMAND_MODULES = [
    "stagectl.cli.plant",
    "stagectl.cli.reproduce",
    "stagectl.cli.tune",
    "stagectl.cli.flexure",
    "stagectl.cli.workspace",
    "stagectl.cli.iso230",
    "stagectl.cli.step",
    "stagectl.cli.track",
    "stagectl.cli.estimate",
    "stagectl.cli.hysteresis",
    "stagectl.cli.pzt",
    "stagectl.cli.loops",
    "stagectl.cli.frf",
    "stagectl.cli.sweep",
]


class OneLineErrors(argparse.ArgumentParser):
    """An argument parser whose errors are one line (and a pointer to ``--help``)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser with every registered sub-command."""
    parser = OneLineErrors(
        prog="stagectl",
        description="Model, simulate, tune and benchmark precision XY positioning stages.")
    from .. import __version__
    parser.add_argument("--version", action="version", version=f"stagectl {__version__}")
    parser.add_argument("-q", "--quiet", action="store_true",
                        help="no progress lines (warnings and errors only)")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug detail in the log")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=OneLineErrors)
    sub.required = True
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def numerical_failures() -> tuple[type[BaseException], ...]:
    """The arithmetic failures that inputs at the edge of the models' range cause
    (``main`` turns them into exit status 2 naming the flags given, never a traceback)."""
    import numpy as np

    return (OverflowError, ZeroDivisionError, FloatingPointError, np.linalg.LinAlgError)


#: Argument names that are read, and that are written, by the sub-commands.
_INPUT_ARGS = ("data", "model", "gains", "plant_model", "check_model", "study")
_OUTPUT_ARGS = ("out", "plot", "plots")


def _check_outputs_are_not_inputs(args: argparse.Namespace) -> None:
    """No command may write over one of its own input files (checked before any work)."""
    from ..io import check_distinct_paths

    def flag(name):
        return "--" + name.replace("_", "-")

    check_distinct_paths({flag(k): getattr(args, k) for k in _INPUT_ARGS
                          if isinstance(getattr(args, k, None), str)},
                         {flag(k): getattr(args, k) for k in _OUTPUT_ARGS
                          if isinstance(getattr(args, k, None), str)})


def _configure_logging(args: argparse.Namespace) -> None:
    """Progress and warnings of the library go to stderr through the ``stagectl`` logger."""
    import logging

    _release_logging()
    log = logging.getLogger("stagectl")
    h = logging.StreamHandler(sys.stderr)
    h._stagectl_cli = True
    h.setFormatter(logging.Formatter("%(message)s" if not args.verbose
                                     else "%(asctime)s %(name)s %(levelname)s: %(message)s"))
    log.addHandler(h)
    h.addFilter(_raise_if_interrupted)
    log.setLevel(logging.WARNING if args.quiet else logging.DEBUG if args.verbose else logging.INFO)
    log.propagate = False


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``stagectl`` console script."""
    argv = sys.argv[1:] if argv is None else list(argv)
    # the command line writes figures to files: a non-interactive backend unless the
    # user chose one (the library itself never picks a backend)
    os.environ.setdefault("MPLBACKEND", "Agg")
    if argv == ["--version"]:               # answered before any sub-command is imported
        from .. import __version__

        print(f"stagectl {__version__}")
        return 0
    try:
        parser = build_parser()
    except KeyboardInterrupt:
        print("stagectl: interrupted", file=sys.stderr)
        return 130
    args = parser.parse_args(argv)
    _configure_logging(args)
    restore = _catch_interrupts()
    try:
        _check_outputs_are_not_inputs(args)
        status = int(args.func(args) or 0)
        _raise_if_interrupted()             # a Ctrl-C that compiled code swallowed
        return status
    except StagectlInputError as exc:
        print(f"stagectl {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except numerical_failures() as exc:   # evaluated only when something was raised
        # inputs at the edge of what the models hold (a value so large or small that the
        # arithmetic fails): a clear exit 2 that names them; -v logs the traceback
        import logging

        logging.getLogger("stagectl").debug("numerical failure", exc_info=True)
        given = " ".join(a for a in argv if a.startswith("-") and a not in ("-q", "-v"))
        print(f"stagectl {args.command}: error: numerical failure ({type(exc).__name__}: "
              f"{str(exc).splitlines()[0] if str(exc) else 'no detail'}): an input is outside the "
              f"range the models hold" + (f"; check {given}" if given else ""), file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("stagectl: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:                 # output piped into head & co.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    except Exception:
        from ..io import INTERRUPT

        if INTERRUPT.is_set():              # the failure of code whose interrupt was swallowed
            print("stagectl: interrupted", file=sys.stderr)
            return 130
        raise
    finally:
        restore()
        _release_logging()


def _raise_if_interrupted(record=None) -> bool:
    """Raise ``KeyboardInterrupt`` if the run was interrupted (also a logging filter:
    the next progress line ends a run whose interrupt compiled code swallowed)."""
    from ..io import INTERRUPT

    if INTERRUPT.is_set():
        raise KeyboardInterrupt
    return True


def _catch_interrupts():
    """Record Ctrl-C in :data:`stagectl.io.INTERRUPT` as well as raising
    ``KeyboardInterrupt``; return the function restoring the previous handler."""
    import signal
    import threading

    from ..io import INTERRUPT

    INTERRUPT.clear()
    if threading.current_thread() is not threading.main_thread():
        return lambda: None

    def on_sigint(signum, frame):
        INTERRUPT.set()
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGINT, on_sigint)
    hook = sys.unraisablehook

    def quiet_hook(unraisable):
        # a Ctrl-C raised inside a C callback (numba's compiler) cannot propagate: the
        # interrupt is recorded, no traceback for it
        if not (INTERRUPT.is_set() and isinstance(unraisable.exc_value, KeyboardInterrupt)):
            hook(unraisable)

    sys.unraisablehook = quiet_hook

    def restore():
        signal.signal(signal.SIGINT, previous)
        sys.unraisablehook = hook
        INTERRUPT.clear()

    return restore


def _release_logging() -> None:
    """Drop the command line's log handler (main() may be called again in one process)."""
    import logging

    log = logging.getLogger("stagectl")
    for h in list(log.handlers):
        if getattr(h, "_stagectl_cli", False):
            log.removeHandler(h)
    log.setLevel(logging.NOTSET)
    log.propagate = True


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
