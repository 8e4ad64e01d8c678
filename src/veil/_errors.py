"""The single exception type of the library (SPEC §0)."""

from __future__ import annotations


class VeilError(ValueError):
    """Bad input to a veil function or command.

    A subclass of :class:`ValueError`, so ``except ValueError`` keeps working. The message
    names the offending argument, what it was, and what is accepted.

    Examples
    --------
    >>> from veil import VeilError
    >>> issubclass(VeilError, ValueError)
    True
    """
