"""The error every check of the wire contract raises (contract and CDR readers alike)."""

from __future__ import annotations


class ContractError(ValueError):
    """A message that breaks the contract. ``kind`` is a short counter key
    (``names``, ``length``, ``non_finite``, ``frame``); the message says what is wrong.
    ``stamp_ns``: the refused message's stamp when it could be read (a wrench), else None."""

    def __init__(self, kind: str, message: str) -> None:
        super().__init__(message)
        self.kind = kind
        self.stamp_ns = None
