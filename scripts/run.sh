#!/usr/bin/env bash
# The main job: sets up ./.venv on a fresh machine, then simulates the paper's applications, the
# trocar and the sinus passage, and prints their metrics. No browser is needed.
#   bash scripts/run.sh                      # the paper's tasks, as shipped in diagrams/
#   bash scripts/run.sh SCENARIO [OPTIONS]   # any scenario, with vf-drake simulate's options
set -euo pipefail
cd "$(dirname "$0")/.."

if [ ! -x .venv/bin/vf-drake ]; then
  python3 -m venv .venv
  .venv/bin/python -m pip install --quiet --upgrade pip >/dev/null
fi
.venv/bin/python -m pip install --quiet -e .

if [ "$#" -gt 0 ]; then
  exec .venv/bin/vf-drake simulate "$@"
fi
for scenario in path_following virtual_rcm trocar suturing suturing_manual sinus_path; do
  echo "== ${scenario}"
  .venv/bin/vf-drake simulate "${scenario}"
  echo
done
