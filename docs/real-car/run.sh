#!/usr/bin/env bash
# The whole path of a user with a real car (docs/identify.md): a MacPherson corner of the shared
# geometry whose spring, damper and tire differ from models/macpherson.urdf (sprung mass known),
# one body accelerometer with noise and bias; a calibration drive at varying speed over a
# profiled road identifies the car, then a drive at varying speed over the measured profile of
# shared/data/roads is recovered and its IRI per 100 m compared with the profile's.
# Usage: docs/real-car/run.sh [work dir] (needs target/release/roadrec and python3)
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
R=${ROADREC:-$here/../../target/release/roadrec}
P=${PROFILE:-$here/../../../shared/data/roads/iri_example_profile_1.txt}
work=${1:-$(mktemp -d)}
mkdir -p "$work" && cd "$work"
TRUTH=spring_stiffness_n_per_m=14000,damper_force_scale=1.3,tire_stiffness_n_per_m=180000
# the "real" car drives (its accelerations are the full multibody corner's)
"$R" road generate --class C --length-m 400 --seed 31 --out cal_profile.csv >/dev/null
python3 "$here/drive.py" cal_profile.csv cal_road_t.csv cal_drive.csv 30 10 2 20 0
"$R" simulate --model macpherson --params $TRUTH --road cal_road_t.csv --speed-mps 1 --rate-hz 512 --out cal_sim.csv >/dev/null
python3 "$here/record.py" cal_sim.csv cal_drive.csv cal_rec.csv 0.01 0.05 speed_mps
python3 "$here/drive.py" "$P" real_road_t.csv real_drive.csv 45 11 3 15 478
"$R" simulate --model macpherson --params $TRUTH --road real_road_t.csv --speed-mps 1 --rate-hz 512 --out real_sim.csv >/dev/null
python3 "$here/record.py" real_sim.csv real_drive.csv real_rec.csv 0.01 0.05 distance_m
# the user's part: identify on the calibration drive, recover the real drive, its IRI
"$R" --json identify --model macpherson --fix sprung_mass_kg=450 --sensors body --accel cal_rec.csv --road cal_profile.csv --correct-mismatch --plot cal_fit.png > cal_id.json
ID=$(python3 -c "import json;p=json.load(open('cal_id.json'))['parameters'];print(','.join(f'{k}={p[k]}' for k in ['sprung_mass_kg','spring_stiffness_n_per_m','damper_force_scale','tire_stiffness_n_per_m']))")
echo "identified: $ID (truth: $TRUTH)"
"$R" recover --model reduced:macpherson --params "$ID" --sensors body --accel real_rec.csv --out real_recovered.csv >/dev/null
awk '$1>=478 && $1<=973.01' "$P" > truth_cut.txt
echo "recovered:"; "$R" road iri real_recovered.csv --segment-m 100
echo "true profile:"; "$R" road iri truth_cut.txt --segment-m 100
