#!/bin/bash
# Unpack the unit archives a device call brought back (campaign.sh) into a results folder here.
#   bash experiments/device/unpack_units.sh /work/.device/<files_at> experiments/results/paper
SRC=${1:?folder with <unit>.tar.gz}; RESULTS=${2:?results folder}
mkdir -p "$RESULTS/units"
for f in "$SRC"/*.tar.gz; do
  [ -e "$f" ] || continue
  u=$(basename "$f" .tar.gz)
  if [ -e "$RESULTS/units/$u/record.json" ]; then echo "$u: already here, kept"; continue; fi
  tmp=$(mktemp -d "$RESULTS/units/.tmp-$u-XXXX") && tar -xzf "$f" -C "$tmp" && mv "$tmp/$u" "$RESULTS/units/$u" \
    && rmdir "$tmp" && echo "$u: unpacked"
done
