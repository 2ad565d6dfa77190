"""The ``vtol-gcs`` subcommands, one module each: ``NAME``, ``HELP``, ``add_arguments(parser)`` and
``run(ctx) -> Result`` (see :mod:`gcs_scripts.cli_support`). Each also runs alone as
``python -m gcs_scripts.commands.<command>``; :mod:`gcs_scripts.cli` gathers them under ``vtol-gcs``."""
