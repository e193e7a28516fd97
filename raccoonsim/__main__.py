"""``python -m raccoonsim ...``: the command line (:func:`raccoonsim.cli.entry`)."""

from .cli import entry

if __name__ == "__main__":
    entry()
