#!/usr/bin/env bash
# Detection accuracy of each shipped model (and the measured variants: flip TTA, input size,
# two-model weighted box fusion) on the shared COCO val2017 indoor set, 9 office classes:
# AP@.5 and AP (pycocotools rules), F1 at score >= 0.25, and F1 at a threshold chosen by 5-fold
# cross-validation over images (chosen on 4/5 of the images, scored on the other 1/5: never
# chosen and scored on the same images), one threshold for all classes and per class.
#
#   bench/detect_accuracy.sh [OUT_DIR]        (default /tmp/vitrine_detect_accuracy)
#   env: BUILD=build  DATA=<shared>/detection/coco_val2017_indoor
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
BUILD="${BUILD:-$here/build}"
DATA="${DATA:-$here/../shared/data/detection/coco_val2017_indoor}"
OUT="${1:-/tmp/vitrine_detect_accuracy}"
V="$BUILD/vitrine"
M="$here/data/models"
S="$here/../shared/data/models"
mkdir -p "$OUT"

run() {  # name, detect options...
  local name="$1"; shift
  [[ -s "$OUT/$name.json" ]] || "$V" detect "$DATA/images/*.jpg" --gt "$DATA/instances.json" --classes interest \
      --conf 0.001 "$@" -o "$OUT/$name.json" >"$OUT/$name.log" 2>&1
}
run yolo-fastest    --model "$M/yolo-fastest-1.1"
run yolo-fastest-xl --model "$S/yolo-fastest-1.1-xl/yolo-fastest-1.1-xl.cfg" --weights "$S/yolo-fastest-1.1-xl/yolo-fastest-1.1-xl.weights"
run picodet-416     --model "$M/picodet-s-416"
run picodet-416-flip --model "$M/picodet-s-416" --flip
run yolox-416       --model "$M/yolox-nano" --input-size 416
run yolox-640       --model "$M/yolox-nano"
run yolox-640-flip  --model "$M/yolox-nano" --flip
[[ -s "$OUT/fused-picodet416-yolox640.json" ]] ||
  "$V" dataset fuse "$OUT/picodet-416.json" "$OUT/yolox-640.json" -o "$OUT/fused-picodet416-yolox640.json" >/dev/null 2>&1

echo "Shared COCO val2017 indoor set ($(ls "$DATA/images" | wc -l) images), 9 office classes; CV = 5-fold over images"
echo
echo "| model | AP@.5 | AP | F1 @ 0.25 | CV F1, one threshold | CV F1, per class |"
echo "|---|---:|---:|---:|---:|---:|"
for name in yolo-fastest yolo-fastest-xl picodet-416 picodet-416-flip yolox-416 yolox-640 yolox-640-flip fused-picodet416-yolox640; do
  "$V" eval detect --gt "$DATA/instances.json" --pred "$OUT/$name.json" --classes interest --sweep >"$OUT/$name.eval.txt" 2>&1
  ap50=$(grep -m1 "IoU=0.50      | area=   all | maxDets=100" "$OUT/$name.eval.txt" | awk '{print $NF}')
  ap=$(grep -m1 "IoU=0.50:0.95 | area=   all | maxDets=100" "$OUT/$name.eval.txt" | awk '{print $NF}')
  f1=$(grep -m1 "^| 0.25 |" "$OUT/$name.eval.txt" | awk -F'|' '{gsub(/ /,"",$5); print $5}')
  cvg=$(grep -m1 "^| one for all classes" "$OUT/$name.eval.txt" | awk -F'|' '{gsub(/ /,"",$5); print $5}')
  cvc=$(grep -m1 "^| per class |" "$OUT/$name.eval.txt" | awk -F'|' '{gsub(/ /,"",$5); print $5}')
  echo "| $name | $ap50 | $ap | $f1 | $cvg | $cvc |"
done
