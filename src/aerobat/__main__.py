"""``python -m aerobat``: the ``aerobat`` command line."""

from aerobat.cli import main

if __name__ == "__main__":
    main()
