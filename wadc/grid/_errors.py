"""Exceptions of the grid package."""


class CaseError(ValueError):
    """A case file or table is malformed or inconsistent.

    The message names the file, the field (for example ``mpc.branch`` or ``table machines: field
    h_s``), the row and the offending value, so that the problem can be found without a debugger.
    """
