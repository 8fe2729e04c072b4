#!/usr/bin/env bash
# Real-object check: generate a small split from a PartNet-Mobility copy, validate the oracle's
# predictions against its public test file, and score them against the private one at zero
# error. Skipped (exit 0) when the folder is missing.
#   bash scripts/check_real_objects.sh [PM_ROOT] [OUT]
# PM_ROOT defaults to ../shared/partnet-mobility-dev beside the repository.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
pm="${1:-$root/../shared/partnet-mobility-dev}"
if [ ! -d "$pm" ]; then
  echo "real-object check: $pm not found, skipped"
  exit 0
fi
out="${2:-$(mktemp -d)}"
py="${CARTBENCH_PYTHON:-$root/.venv/bin/python}"
export PYTHONPATH="$root${PYTHONPATH:+:$PYTHONPATH}"
"$py" -m cartbench generate --preset demo --source partnet-mobility "$pm" \
  --samples 1,1,1 --points 256 --out "$out/data" --no-progress
"$py" -m cartbench predict --method oracle --data "$out/data/test.h5" \
  --out "$out/oracle.h5" --allow-labels
"$py" -m cartbench validate "$out/oracle.h5" --data "$out/data/test_public.h5" --strict
"$py" -m cartbench evaluate "$out/oracle.h5" --data "$out/data/test_private.h5" \
  --json "$out/report.json" > "$out/report.txt"
"$py" - "$out/report.json" "$out/data/report.json" <<'PY'
import json
import sys

report = json.load(open(sys.argv[1]))
gen = json.load(open(sys.argv[2]))
t1 = report["table1"]["rows"]
errors = {k: t1[k]["avg"] for k in ("axis_direction_deg", "axis_position_D")}
errors["motion_revolute_deg"] = t1["motion"]["avg_revolute"]
errors["motion_prismatic_D"] = t1["motion"]["avg_prismatic"]
bad = {k: v for k, v in errors.items() if v is not None and abs(v) > 1e-4}
cats = sorted(report["penalised"])
print(f"real-object check: {sum(gen['samples'].values())} samples, categories {cats}, "
      f"{gen['collision_redraws']} collision redraws; oracle errors {errors} (deg, D)")
if bad:
    sys.exit(f"real-object check: the oracle should score zero error, got {bad}")
PY
