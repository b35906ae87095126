"""The ``ddtv`` command line, called in-process through ``controller.cli.main`` (and twice
through the installed entry point): a module of tests for each command."""
