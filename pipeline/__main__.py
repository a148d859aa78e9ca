"""`python -m pipeline`: the same command line as the `pipeline` script."""

from pipeline.cli import app

app(prog_name="pipeline")
