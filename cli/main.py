"""Entry point of the `uniact-adapt` command: registers the commands and turns user errors into
one line on stderr and exit status 1."""

from __future__ import annotations

import sys

from uniact_adapt.errors import UniactError
from uniact_adapt_cli import model_commands, pretrain_commands, robot_commands, sim_commands, train_commands  # noqa: F401  (registers commands)
from uniact_adapt_cli.app import app


def main() -> None:
    try:
        app()
    except UniactError as error:
        print(f"error: {error}", file=sys.stderr)
        sys.exit(1)


if __name__ == "__main__":
    main()
