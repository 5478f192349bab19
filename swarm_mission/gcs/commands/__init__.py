"""One module per ``swarm-mission`` subcommand; each defines ``register(subparsers)``."""
