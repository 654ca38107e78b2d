"""``python -m tensegrity_mpc`` runs the command line."""

from tensegrity_mpc.cli import main

main()
