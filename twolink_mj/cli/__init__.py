"""The ``twolink`` command line: one module per subcommand, all registered in :mod:`.main`."""
