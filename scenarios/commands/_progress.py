"""Progress output that stays quiet under --json and in CI (CI=true), so logs hold figures only."""
from __future__ import annotations

import os
import sys
from typing import Callable


def reporter(args) -> Callable[[str], None] | None:
    """None when quiet (--json or CI): callers then print nothing, workers included."""
    quiet = getattr(args, "json", False) or os.environ.get("CI", "").lower() in ("1", "true", "yes")
    if quiet:
        os.environ["TQDM_DISABLE"] = "1"  # model-loading bars too, in this process and its workers
        return None
    return lambda message: print(f"  {message}", file=sys.stderr, flush=True)
