"""The command-line entry points: one thin module per command; no argument parsing anywhere else."""
