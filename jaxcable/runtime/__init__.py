"""What a process needs once, below the physics: the persistent compilation cache and the traced programs
stored beside it."""

from importlib.metadata import PackageNotFoundError, version as _distribution_version


def jaxcable_version() -> str:
    """The installed jaxcable distribution's version ("unknown (not installed)" in a bare source tree)."""
    try:
        return _distribution_version("jaxcable")
    except PackageNotFoundError:
        return "unknown (not installed)"
