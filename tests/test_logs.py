"""Log lines from several processes on one stream stay whole: ndod and its service process share the
daemon's stderr (journald under systemd), and a JSON line split by another process's line is lost to
every reader (found in a clean-clone run: `{...rt_setup...}{...service_started...}` on one line)."""

from __future__ import annotations

import json
import subprocess
import sys

WRITER = r"""
import sys
from ndoarm.logs import setup
log = setup("info", json=True)
for i in range(int(sys.argv[2])):
    log.info("line", writer=sys.argv[1], i=i, pad="x" * 200)
"""


def test_two_processes_logging_to_one_stream_never_split_a_line(tmp_path):
    out = tmp_path / "shared.log"
    n = 4000
    with out.open("w") as f:
        procs = [
            subprocess.Popen([sys.executable, "-c", WRITER, w, str(n)], stdout=f, stderr=f) for w in "ab"
        ]
        assert all(p.wait(120) == 0 for p in procs)
    lines = out.read_text().splitlines()
    bad = [x for x in lines if not _is_json(x)]
    assert not bad, (len(bad), bad[:2])
    assert len(lines) == 2 * n


def _is_json(line: str) -> bool:
    try:
        json.loads(line)
    except ValueError:
        return False
    return True
