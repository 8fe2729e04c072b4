"""Errors users see. The CLI prints their message (no traceback) and exits with status 2."""


class CartbenchError(Exception):
    """A user-facing error: the message names the file, sample or field, what was expected and
    what came."""


class DataFormatError(CartbenchError, ValueError):
    """A data, prediction or source file does not follow its format."""
