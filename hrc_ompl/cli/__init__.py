"""Command-line interface: ``hrc-ompl <command>``."""
