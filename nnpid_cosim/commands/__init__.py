"""Subcommands of the ``nnpid-cosim`` command line, one module each."""
