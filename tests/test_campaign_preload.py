"""A stop signal while the campaign preloads the report's libraries (cli/campaign.py) stops
the campaign at once, and the import, in its own thread, is never cut half-way."""

from __future__ import annotations

import subprocess
import sys

# In a fresh interpreter (matplotlib not yet imported): SIGTERM is sent to the process in the
# middle of matplotlib's import (when its colorizer module is looked up), as a `kill` may
# land while the first rows are being written. The import then waits until the main thread
# has stopped (or 60 s): a stop held until the import's end would never come.
SCRIPT = """
import os, signal, sys, threading, time
from microdex.campaign.signals import StopSignals
from microdex.cli.campaign import preload_report

main_stopped = threading.Event()

class SigtermWhenLookedUp:
    sent = False
    stopped_during_import = False
    def find_spec(self, name, path=None, target=None):
        if name == "matplotlib.colorizer" and not self.sent:
            SigtermWhenLookedUp.sent = True
            os.kill(os.getpid(), signal.SIGTERM)
            SigtermWhenLookedUp.stopped_during_import = main_stopped.wait(60)
        return None

sys.meta_path.insert(0, SigtermWhenLookedUp())
stop = StopSignals()
with stop:
    try:
        thread = preload_report()
        time.sleep(120)
        print("not stopped")
    except KeyboardInterrupt:
        main_stopped.set()
        print("stopped", stop.signum)
thread.join()
import microdex.campaign.report
from microdex.campaign.figures import Figure
print("report importable", SigtermWhenLookedUp.stopped_during_import)
"""


def test_a_signal_during_the_report_preload_stops_at_once_and_keeps_the_import_whole() -> None:
    got = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True,
                         timeout=180)
    assert got.returncode == 0, got.stderr
    assert got.stdout.split("\n")[:2] == ["stopped 15", "report importable True"]
