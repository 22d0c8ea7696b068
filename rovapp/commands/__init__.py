"""Sub-commands of the ``rovapp`` CLI, one module each.

Each module exposes ``register(subparsers)``, which adds its parser and sets
``handler=<callable(argparse.Namespace) -> int>`` as a default; :mod:`rovapp.cli` lists them.
"""
