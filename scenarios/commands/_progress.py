"""Progress output that stays quiet under --json and in CI (CI=true), so logs hold figures only."""
from __future__ import annotations

import os
import sys
from typing import Callable


def reporter(args) -> Callable[[str], None]:
    quiet = getattr(args, "json", False) or os.environ.get("CI", "").lower() in ("1", "true", "yes")
    if quiet:
        return lambda message: None
    return lambda message: print(f"  {message}", file=sys.stderr, flush=True)
