#!/usr/bin/env bash
# Issue 28: the new scenarios that today's model does not hold in MuJoCo, planned (seed 1) and replayed
# on issue 27's calibrated model (sim.limb_clearance = 0.01, sim.stability_margin = 0.01); writes
# target/terrain-calibrated/ and its summary. Run from the workspace root after cargo build --release.
for n in block gap slope-15deg rocks dem; do
  d=target/terrain-calibrated; sc=$d/$n.toml
  sed -e "s#\"\.\./robots/#\"$PWD/robots/#" -e "s#\"\.\./maps/#\"$PWD/maps/#" \
      -e "s/^contact_tolerance = \(.*\)$/contact_tolerance = \1\nlimb_clearance = 0.01/" \
      -e "s/^stability_margin = .*$/stability_margin = 0.01/" scenarios/$n.toml > $sc
  timeout 600 target/release/selfplan plan $sc --seed 1 --quiet --out $d/$n.json > $d/$n-plan.log 2>&1
  timeout 600 target/release/selfplan physics $sc $d/$n.json --out $d/$n > $d/$n-physics.log 2>&1
  echo "$n $(grep -o '"reached": *[a-z]*' $d/$n.json) $(grep -o '"evaluations": *[0-9]*' $d/$n.json) $(grep verdict $d/$n-physics.log)" >> $d/summary
done
