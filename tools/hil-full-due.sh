#!/usr/bin/env bash
# Is `make hil-full` due? Finds the newest docs/results/<date>-hil-full.md (out/hil-full/results.md of a
# run, copied there), reads the commit it was measured at ("commit <sha>" in its first line) and counts
# the commits since that changed the code the experiments measure. Prints a line either way; exit 0
# (information for the operator, not a gate).
cd "$(dirname "$0")/.."
WATCHED=(src/ndoarm/control src/ndoarm/sim src/ndoarm/motor src/ndoarm/daemon src/ndoarm/trajectory
  src/ndoarm/data src/ndoarm/offline src/ndoarm/telemetry src/ndoarm/bus.py src/ndoarm/bus_fast.py
  src/ndoarm/cli tests/hil/conftest.py tests/hil/test_hil_experiment.py tests/hil/platform_runs.py
  tools/hil.sh)
last=$(ls docs/results/*-hil-full.md 2>/dev/null | sort | tail -1)
if [ -z "$last" ]; then echo "hil-full: no results in docs/results/ yet: run make hil-full"; exit 0; fi
sha=$(head -1 "$last" | grep -o 'commit [0-9a-f]\{7,40\}' | cut -d' ' -f2)
if [ -z "$sha" ] || ! git cat-file -e "$sha^{commit}" 2>/dev/null; then
  echo "hil-full: $last names no commit this clone has; cannot tell whether it is current"; exit 0
fi
n=$(git rev-list --count "$sha..HEAD" -- "${WATCHED[@]}")
if [ "$n" = 0 ]; then echo "hil-full: $last is current (measured at $sha)"
else echo "hil-full: $last was measured at $sha; $n commits since changed what it measures: run make hil-full"
fi
