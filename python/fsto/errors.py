"""The exceptions fsto raises (catch :class:`FstoError` for all of them), and the checks that
raise them for bad settings."""

import math
import os


class FstoError(Exception):
    """Base of every error raised by fsto."""


class InvalidInputError(FstoError, ValueError):
    """An argument or document is malformed; the message names the field and the value."""


class GridTooLargeError(InvalidInputError):
    """The grid would need more memory than allowed; use a coarser resolution or raise the limit."""


class StartBlockedError(InvalidInputError):
    """The start node is occupied at t = 0, so no collision-free path can leave it."""


class SolverError(FstoError):
    """The NLP solver raised instead of returning (an internal error, reported with its message)."""


class OutputError(FstoError, OSError):
    """A file could not be written; the message names the path and why. What was there before is
    left as it was."""

    def __init__(self, path: "os.PathLike[str] | str", reason: str) -> None:
        super().__init__(f"cannot write {os.fspath(path)!r}: {reason}")
        self.path = os.fspath(path)
        self.reason = reason


class PlanningFailedError(FstoError):
    """Raised by ``PlanResult.raise_for_status()``; ``status`` and ``result`` tell what failed."""

    def __init__(self, status: str, message: str, result: object) -> None:
        super().__init__(message)
        self.status = status
        self.result = result


def require(ok: bool, field: str, message: str) -> None:
    """Raises :class:`InvalidInputError` naming ``field`` (``OcpSettings.elements``) unless ``ok``."""
    if not ok:
        raise InvalidInputError(f"{field}: {message}")


# fsto's working range: every length (m), time (s), speed and rate of a scenario or a setting lies
# within +-LARGEST, and every one that must be positive is at least SMALLEST. Beyond them squares of
# lengths and ratios of rates leave double precision, and grids and samples outgrow any memory.
LARGEST, SMALLEST = 1e6, 1e-6


def is_number(value: object) -> bool:
    """A finite real number, not a bool (an integer too large for a float is not one)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


def shown(value: object, width: int = 60) -> str:
    """``repr(value)`` for an error message, kept short: an integer of more than 20 digits by its
    size (Python refuses to print one of more than 4,300), a long text cut."""
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 64:
        return f"an integer of about {int(value.bit_length() * math.log10(2)) + 1} digits"
    try:
        text = repr(value)
    except ValueError:
        return f"a {type(value).__name__} holding a huge integer"
    return text if len(text) <= width else text[: width - 3] + "..."


def is_count(value: object, least: int) -> bool:
    """An integer (not a bool) of at least ``least``."""
    return isinstance(value, int) and not isinstance(value, bool) and value >= least
