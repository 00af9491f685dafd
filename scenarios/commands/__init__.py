"""One module per `falh-sim` subcommand; each defines NAME, HELP, add_arguments(p) and run(args)."""
