"""The error a user can fix: bad input or a bad stored file.

``UserError`` is a ``ValueError`` (so code that catches ValueError keeps working); its message is one
line that names the flag, value or file and says what to do about it. ``lepjax.cli.main`` prints it
without a traceback and exits with status 2.
"""


class UserError(ValueError):
    """Bad input or a corrupt / unwritable file; the message names it and the fix."""


__all__ = ["UserError"]
