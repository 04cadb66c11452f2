#!/bin/bash
# Unpack the unit archives a device call brought back (campaign.sh) into a results folder here.
#   bash experiments/device/unpack_units.sh /work/.device/<files_at> experiments/results/paper
SRC=${1:?folder with <unit>.tar.gz}; RESULTS=${2:?results folder}
mkdir -p "$RESULTS/units"
if [ -e "$SRC/campaign.json" ]; then  # the configs the worker ran: needed by `campaign status`, `bench runs`
  if [ -e "$RESULTS/campaign.json" ]; then echo "campaign.json: already here, kept"
  else cp "$SRC/campaign.json" "$RESULTS/campaign.json.tmp" && mv "$RESULTS/campaign.json.tmp" "$RESULTS/campaign.json" \
    && echo "campaign.json: copied"; fi
fi
for f in "$SRC"/*.tar.gz; do
  [ -e "$f" ] || continue
  u=$(basename "$f" .tar.gz)
  if [ -e "$RESULTS/units/$u/record.json" ]; then echo "$u: already here, kept"; continue; fi
  tmp=$(mktemp -d "$RESULTS/units/.tmp-$u-XXXX") && tar -xzf "$f" -C "$tmp" && mv "$tmp/$u" "$RESULTS/units/$u" \
    && rmdir "$tmp" && echo "$u: unpacked"
done
