"""The command line, one module per subcommand: each holds its argparse options
(``add_arguments(parser)``) and ``run(args) -> exit code``, and calls the typed functions of
the layers below; nothing else in the package parses arguments."""
