#!/usr/bin/env bash
# The method's cost per pyramid level with the pose moved along the viewing ray from the GT (-80..+80 mm, 10 mm
# steps; the reference rendered at the GT): a flat profile means the frame does not observe the distance.
# usage: tools/real_tracker/ray_profile.sh VIDEO FRAME OBJECT MODE [pixtrack refine options]
set -euo pipefail
video=$1; frame=$2; object=$3; mode=$4; shift 4
"${PIXTRACK:-target/release/pixtrack}" refine --dataset "${DATASET:-../shared/ycb}" --video "$video" --frame "$frame" \
  --object "$object" --mode "$mode" --perturb 0,0 --ray-profile 80:10 "$@" 2>/dev/null | python3 -c '
import json, sys
for e in json.load(sys.stdin)["ray_profile"]:
    print("%+5.0f mm  " % e["offset_mm"] + "  ".join("stride %d %.4f" % (l["stride"], l["cost"]) for l in e["levels"]))'
