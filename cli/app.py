"""The Typer application every command module registers on."""

import typer

app = typer.Typer(
    name="uniact-adapt",
    help="Adapt a pretrained UniAct model to a new robot: scaffold, collect, train, evaluate.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_show_locals=False,
)
