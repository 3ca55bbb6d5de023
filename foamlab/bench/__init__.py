"""``python -m foamlab bench ...``: the benchmarks behind docs/ (one module each)."""

import os

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def shown_command(words) -> str:
    """The command's words as a generated page shows them: paths inside the repository relative to
    it (a page names files by their path in the repository, never by one of the machine it ran on)."""
    out = []
    for w in words:
        if os.path.isabs(w) and (w == REPO or w.startswith(REPO + os.sep)):
            w = os.path.relpath(w, REPO)
        out.append(w)
    return " ".join(out)
