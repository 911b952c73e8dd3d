"""Text from the bus, made safe to print: a terminal must never run what a client sent.

A key, a run id or a service name arrives from any client; printed raw, an escape
sequence in it could clear the screen, move the cursor or fake a line of output.
:func:`shown` writes every character that is not printable (control characters, C1
codes, bidirectional overrides, zero-width marks) as its Python escape.
"""

from __future__ import annotations


def shown(text: object) -> str:
    """``text`` as a string with each non-printable character escaped (``\\x1b``, ``\\u202e``)."""
    value = str(text)
    if value.isprintable():
        return value
    return "".join(ch if ch.isprintable() else ascii(ch)[1:-1] for ch in value)
