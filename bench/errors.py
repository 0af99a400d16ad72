"""The bench's one error tree; `bench.cli.main` maps each branch to an exit code once.

    BenchError
    ├── UserInputError   bad input from the user (a flag, a file, a parameter): exit 2
    └── RunFailure       the work ran and failed (a fit that fails its quality check, a link
                         that loses frames, a firmware that did not do its job): exit 1

Library modules raise these (or subclasses named for their part, e.g. a transport's open error
is a UserInputError when the user named a port that does not exist); none of them imports the CLI.
"""

from __future__ import annotations


class BenchError(Exception):
    """Root of every error the bench raises on purpose."""

    exit_code = 1


class UserInputError(BenchError, ValueError):
    """A problem with the user's input: printed as one line without a traceback, exit 2."""

    exit_code = 2


class RunFailure(BenchError, RuntimeError):
    """The requested work ran but failed its own check: printed as one line, exit 1."""

    exit_code = 1


# The name the CLI modules have always used.
UserError = UserInputError
