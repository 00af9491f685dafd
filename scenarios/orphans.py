"""Child processes of an eval (pool workers, forked query copies) that outlive a killed parent
would run on unseen; each watches its parent and exits when it is gone."""
from __future__ import annotations

import os
import threading
import time


def exit_with_parent(parent_pid: int) -> None:
    """Start a daemon thread that ends this process once parent_pid is no longer its parent."""
    def watch() -> None:
        while True:
            time.sleep(2.0)
            if os.getppid() != parent_pid:
                os._exit(1)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()
