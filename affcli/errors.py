"""Errors that the CLI turns into one line on stderr and exit code 2 (bad input) or 1 (runtime)."""


def error_text(err: BaseException, limit: int = 200) -> str:
    """``Type: message`` of a foreign exception on one line (zarr and numcodecs messages may span
    lines), at most about `limit` characters: for messages that wrap it."""
    text = " ".join(str(err).split())
    if len(text) > limit:
        text = text[: limit - 3] + "..."
    return f"{type(err).__name__}: {text}" if text else type(err).__name__


class AffcliError(Exception):
    """Base class. `exit_code` 2 means bad usage or bad input (the user can fix it)."""

    exit_code = 2


class ConfigError(AffcliError):
    """A malformed or inconsistent scenario / model configuration."""


class StoreError(AffcliError):
    """A missing, corrupt, foreign or otherwise unusable dataset store."""


class InputError(AffcliError):
    """A bad file or value given on the command line."""
