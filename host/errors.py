"""User-facing errors: raised for bad input, printed as one line, exit status 2."""


class UserError(Exception):
    """A mistake in the user's input (file, flag, port, config). Never a bug."""
