"""`falh-sim replay FILE.rrd`: open a recording in the Rerun viewer (or serve the web viewer locally)."""
from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

from scenarios.errors import ScenarioError

NAME = "replay"
HELP = "open a Rerun recording (--web serves the web viewer on 127.0.0.1 only)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("file", help="a .rrd recording written by --rrd or falh-sim demo")
    p.add_argument("--web", action="store_true", help="serve the bundled web viewer on 127.0.0.1")
    p.add_argument("--port", type=int, default=9090, help="web viewer port (with --web)")
    p.add_argument("--print-command", action="store_true", help="print the viewer command instead of running it")


def viewer_command(path: Path, web: bool, port: int) -> list[str]:
    cmd = [sys.executable, "-m", "rerun"]
    if web:
        # Bound to loopback only: a replay must never be reachable from other machines.
        cmd += ["--serve-web", "--bind", "127.0.0.1", "--web-viewer-port", str(port)]
    return cmd + [str(path)]


def run(args: argparse.Namespace) -> None:
    path = Path(args.file)
    if not path.is_file():
        raise ScenarioError(f"{path}: no such recording")
    cmd = viewer_command(path, args.web, args.port)
    if args.print_command:
        print(" ".join(cmd))
        return None
    completed = subprocess.run(cmd, check=False)
    if completed.returncode != 0:
        raise ScenarioError(f"the Rerun viewer exited with status {completed.returncode}")
    return None
