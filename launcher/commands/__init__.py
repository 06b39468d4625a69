"""One module per ``swarm`` subcommand; each exposes ``register(subparsers)``."""
