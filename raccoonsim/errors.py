"""The one exception type a user can cause.

Every error that bad input can produce (bad YAML, unknown key, out-of-range value, missing
file, impossible geometry) is raised as :class:`ScenarioError`, carrying the file and the
dotted key path, so the CLI can print it on one line and exit 2.
"""

from __future__ import annotations


class ScenarioError(Exception):
    """A user-caused input error, located by file and dotted key path."""

    def __init__(self, source: str, key: str | None, message: str):
        self.source = str(source)
        self.key = key
        self.message = " ".join(str(message).split())  # always one line
        # the three parts are the exception's args, so that ``type(exc)(*exc.args)`` (simpy re-raising
        # a process's error, pickling to a sweep's client) makes the same error again
        super().__init__(self.source, self.key, self.message)

    def __str__(self) -> str:
        return self.one_line()

    def one_line(self) -> str:
        where = self.source if not self.key else f"{self.source}: {self.key}"
        return f"{where}: {self.message}"


def missing_file(path: object, what: str) -> str:
    """Why ``path`` is not a readable file, for the one line: ``no such <what>``, or a symlink loop."""
    import os

    text = os.fspath(path) if isinstance(path, (str, os.PathLike)) else str(path)
    try:
        os.stat(text)
    except OSError as exc:
        import errno

        if exc.errno == errno.ELOOP:
            return f"no such {what}: the path is a loop of symbolic links"
    except ValueError:  # a NUL byte in the path
        return f"no such {what}: not a valid path"
    return f"no such {what}"
