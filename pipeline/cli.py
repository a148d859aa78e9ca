"""The `pipeline` command line (typer)."""

import typer

app = typer.Typer(
    help="Re-run the experiments of Balch's 'Behavioral Diversity in Learning Robot Teams'.",
    no_args_is_help=True,
    add_completion=False,
)


@app.callback()
def main() -> None:
    """Plan, run, resume, reduce and query studies of learning robot teams."""
