"""A stop signal during the campaign's preload of the report's libraries (cli/campaign.py)
stops the campaign after the import, never inside it."""

from __future__ import annotations

import subprocess
import sys

# In a fresh interpreter (matplotlib not yet imported): SIGTERM is sent to the process in the
# middle of matplotlib's import (when its colorizer module is looked up), as a `kill` may
# land while the first rows are being written.
SCRIPT = """
import os, signal, sys
from microdex.campaign.signals import StopSignals
from microdex.cli.campaign import preload_report

class SigtermWhenLookedUp:
    sent = False
    def find_spec(self, name, path=None, target=None):
        if name == "matplotlib.colorizer" and not self.sent:
            SigtermWhenLookedUp.sent = True
            os.kill(os.getpid(), signal.SIGTERM)
        return None

sys.meta_path.insert(0, SigtermWhenLookedUp())
stop = StopSignals()
with stop:
    try:
        preload_report()
        print("not stopped")
    except KeyboardInterrupt:
        print("stopped", stop.signum)
import microdex.campaign.report
from microdex.campaign.figures import Figure
print("report importable", SigtermWhenLookedUp.sent)
"""


def test_a_signal_during_the_report_preload_stops_after_the_import() -> None:
    got = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True,
                         timeout=120)
    assert got.returncode == 0, got.stderr
    assert got.stdout.split("\n")[:2] == ["stopped 15", "report importable True"]
