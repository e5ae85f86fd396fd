"""The exception raised for every problem with a dataset on disk."""

from __future__ import annotations

__all__ = ["DatasetError"]


class DatasetError(ValueError):
    """A dataset is missing, inconsistent or holds a file that cannot be used.

    The message always names the offending file or folder. It subclasses
    ``ValueError`` so callers that already catch bad values keep working.
    """
