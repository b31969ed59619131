"""Exceptions of the coupling library.

CouplingError is the root; everything the library raises on purpose derives
from it (or from ValueError for bad arguments, so callers can catch either).
"""
import difflib


class CouplingError(RuntimeError):
    """A coupling operation could not be completed."""


class ConfigError(CouplingError, ValueError):
    """A case file or parameter table is invalid; the message names file and key."""


class ProtocolError(CouplingError):
    """The peers disagree about the interface set-up or call order."""


class SamplingError(CouplingError, ValueError):
    """A sampler found no data to interpolate from; the message names the query point."""


class CouplingTimeout(CouplingError, TimeoutError):
    """A fetch or barrier waited longer than the interface timeout for a peer."""


class PeerFinished(CouplingError):
    """A peer closed its interface and will never commit the time asked for."""


def did_you_mean(name: str, choices) -> str:
    """' (did you mean 'x'?)' for the choice closest to a misspelled name, else ''."""
    close = difflib.get_close_matches(name, list(choices), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""
