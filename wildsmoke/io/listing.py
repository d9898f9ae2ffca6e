"""Names listed in the readers' error messages: a few of them, and how many more."""

LISTED = 5  # names an error message lists before "and N more"


def few(names: list[str], limit: int = LISTED) -> str:
    """The first ``limit`` of ``names`` joined by commas, then `` and N more`` for the rest."""
    shown = ", ".join(names[:limit])
    return shown + (f" and {len(names) - limit} more" if len(names) > limit else "")
