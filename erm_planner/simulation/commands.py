"""erm-plan sub-commands of this package (filled in by its implementation)."""


def register(subparsers) -> None:
    """Add this package's sub-commands to the erm-plan parser."""
