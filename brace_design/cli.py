"""The ``brace-design`` command. Each stage registers its subcommand from ``brace_design.commands``.

User errors (:class:`~brace_design.errors.BraceDesignError`, bad files) print one line to stderr
and exit with code 2; unexpected errors print one line and exit 1, with the traceback only under
``BRACE_DESIGN_DEBUG=1``. A failed check (``run``, ``view --check``, ``verify``) is exit 3. Every
command's ``--help`` ends with these codes (:data:`brace_design.commands.common.EXIT_CODES`).
"""

from __future__ import annotations

import os
import sys
from importlib import import_module

import typer

from . import __version__
from .commands.common import EXIT_CODES
from .errors import BraceDesignError

#: the subcommands in ``--help`` order, one line each: ``brace_design/commands/<name>.py`` with a
#: ``register(app)`` function
COMMANDS = (
    "fit",
    "optimise",
    "export",
    "simulate",
    "control_study",
    "run",
    "view",
    "sweep",
    "population",
    "replay",
    "verify",
)

app = typer.Typer(
    name="brace-design",
    help="Design patient-specific robotic scoliosis braces: scan -> rings -> anchors -> parts -> "
         "validation. Lengths are shown in mm and angles in degrees.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

for _name in COMMANDS:
    import_module(f"{__package__}.commands.{_name}").register(app)
# one wording of the exit codes at the end of every command's --help (a command may add its own)
for _cmd in app.registered_commands:
    _cmd.epilog = f"{_cmd.epilog}\n\n{EXIT_CODES}" if _cmd.epilog else EXIT_CODES


def _show_version(value: bool) -> None:
    if value:
        print(f"brace-design {__version__}")
        raise typer.Exit(0)


@app.callback(epilog=EXIT_CODES)
def _root(version: bool = typer.Option(False, "--version", callback=_show_version, is_eager=True,
                                       help="Print the toolkit version and exit.")) -> None:
    """brace-design: patient-specific robotic scoliosis braces."""


def main(argv: list[str] | None = None) -> int:
    """Entry point: run the app, turning user errors into one-line messages."""
    debug = os.environ.get("BRACE_DESIGN_DEBUG") == "1"
    try:
        rc = app(args=argv, standalone_mode=False)  # typer.Exit(n) comes back as n here
    except SystemExit as e:
        return int(e.code or 0)
    except typer.TyperException as e:  # usage errors: missing argument, unknown option ...
        show = getattr(e, "show", None)
        if show is not None:
            show()
        else:
            print(f"error: {e}", file=sys.stderr)
        return int(getattr(e, "exit_code", 2) or 2)
    except (BraceDesignError, FileNotFoundError, IsADirectoryError, PermissionError) as e:
        if debug:
            raise
        print(f"error: {e}", file=sys.stderr)
        return 2
    except FileExistsError as e:  # a path in the way of an output: the user's to move, not a bug
        if debug:
            raise
        print(f"error: {e.filename or e} already exists; remove or rename it, or choose another "
              "--out (commands that write a folder also take --force, which moves it aside)",
              file=sys.stderr)
        return 2
    except (typer.Abort, KeyboardInterrupt):
        print("aborted", file=sys.stderr)
        return 130
    except Exception as e:  # noqa: BLE001 - last line of defence for an orthotist
        if debug:
            raise
        print(f"internal error: {type(e).__name__}: {e} (set BRACE_DESIGN_DEBUG=1 for the "
              "traceback and please report it)", file=sys.stderr)
        return 1
    return int(rc or 0)


if __name__ == "__main__":
    sys.exit(main())
