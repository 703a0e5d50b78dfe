#!/usr/bin/env bash
# Proposed .ci/run: set everything up on this machine, run the README's (fast) test command, then
# the slow tests, with the slowest tests listed after each (--durations=25). The fast suite answers
# first, so a failure there shows in minutes; the slow one (long experiments, big meshes, Dask
# clusters, windows under Xvfb) keeps CI covering every test.
set -euo pipefail
cd "$(dirname "$0")/.."
export GRASPKIT_SHARED=../shared
# the optional graspkit[parquet] extra (pandas, pyarrow: ~70 MB, ~15 s) so batch's DataFrame and
# summary.parquet are tested too (tests/test_batch.py requires them when CI is set)
bash scripts/setup.sh && .venv/bin/python -m pip install -q -e ".[parquet]"
tests=(tests plugins/graspkit-isotropy/tests)
echo "== fast tests (the README's test command)"
.venv/bin/python -m pytest -q -p no:dash -m "not slow" --durations=25 "${tests[@]}"
echo "== slow tests"
.venv/bin/python -m pytest -q -p no:dash -m slow --durations=25 "${tests[@]}"
