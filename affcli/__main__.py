"""`python -m affcli …`: the CLI, as torchrun starts it (`torchrun --nproc-per-node N -m affcli train …`)."""

from affcli.cli.app import main

if __name__ == "__main__":
    main()
