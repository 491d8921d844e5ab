"""``python -m selfassess``: the ``selfassess`` command."""

from selfassess.cli.main import main

if __name__ == "__main__":
    main()
