#!/usr/bin/env bash
# One refine per real clip-object, started at the dataset's GT of one frame: where the method's cost minimum lies
# (final ADD mm, rotation error deg, and the translation error along / across the viewing ray, mm).
# usage: tools/real_tracker/frame1_from_gt.sh MODE [pixtrack refine options, e.g. --method-json '{...}']
# env: DATASET (default ../shared/ycb: the real clips; a twin folder works too), FRAME (default 1), PIXTRACK (default target/release/pixtrack)
set -uo pipefail
mode=$1; shift
root=${DATASET:-../shared/ycb}; frame=${FRAME:-1}; bin=${PIXTRACK:-target/release/pixtrack}
for clip in "0001 003_cracker_box" "0001 004_sugar_box" "0001 006_mustard_bottle" "0002 006_mustard_bottle" \
            "0049 004_sugar_box"; do
  read -r video object <<<"$clip"
  [ -e "$root/data/$video/$(printf %06d "$frame")-meta.mat" ] || { echo "$video $object: not in $root"; continue; }
  "$bin" refine --dataset "$root" --video "$video" --frame "$frame" --object "$object" --mode "$mode" \
    --perturb 0,0 "$@" 2>/dev/null | python3 -c '
import json, sys
d = json.load(sys.stdin); e = d["final_ray_errors"]
print("%s %-20s ADD %6.1f mm  rot %5.2f deg  along-ray %+6.1f mm  across %5.1f mm" % (sys.argv[1], sys.argv[2],
      d["final_add_mm"], d["final_rot_err_deg"], e["along_ray_mm"], e["across_ray_mm"]))' "$video" "$object"
done
