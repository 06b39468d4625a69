"""User-facing errors: the CLI prints them without a traceback and exits with code 2."""


class UsageError(Exception):
    """Bad input from the user: a file, key or argument that cannot be used.

    The message must name what is wrong (file, key, argument) and why.
    """
