#!/usr/bin/env bash
# Middlebury templeSparseRing: our ring-pair stereo (bench_temple_mvs with S-ELAS and
# OpenCV SGBM) next to COLMAP 3.8 (Debian package, CPU only), all scored by
# bench_temple_mvs with the same GT-free measures (see bench/temple_mvs.cc).
#
#   bench/temple_vs_colmap.sh [OUT_DIR]          (default /tmp/vitrine_temple_vs_colmap)
#   env: BUILD=build  DATA=<shared>/slam/middlebury_templeSparseRing  THREADS=0 (all cores)
#        MESH=tsdf|poisson|none (mesh of the S-ELAS robotics run; not in its time)
#
# COLMAP: feature_extractor (SIFT on the CPU, one PINHOLE camera with the known
# intrinsics), exhaustive_matcher, mapper (intrinsics fixed), model_aligner (similarity
# to the calibrated camera centres C = -R^T t, so the model is in the data set's metric
# frame), model_converter to PLY and TXT (the tracks give each point's views). Also the
# same matches triangulated with the calibrated poses (point_triangulator): no alignment
# error, all views. Dense patch_match_stereo needs CUDA; it is tried and, when it
# refuses, the sparse clouds are what is compared.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
BUILD="${BUILD:-$here/build}"
DATA="${DATA:-$here/../shared/data/slam/middlebury_templeSparseRing}"
THREADS="${THREADS:-0}"
MESH="${MESH:-tsdf}"
OUT="${1:-/tmp/vitrine_temple_vs_colmap}"
bench="$BUILD/bench/bench_temple_mvs"

[[ -x "$bench" ]] || { echo "missing $bench: build it first (cmake --build $BUILD --target bench_temple_mvs)" >&2; exit 1; }
[[ -f "$DATA/templeSR_par.txt" ]] || { echo "$DATA: no templeSR_par.txt (set DATA=...)" >&2; exit 1; }
mkdir -p "$OUT"
DATA="$(cd "$DATA" && pwd)"
OUT="$(cd "$OUT" && pwd)"
case "$OUT" in "$(cd "$here/../shared" 2>/dev/null && pwd)"*) echo "OUT_DIR must be outside ../shared (read-only)" >&2; exit 1 ;; esac

# Runs "$@" with its output in $OUT/logs/NAME.log; appends "NAME wall user sys" to $times.
times="$OUT/times.txt"
mkdir -p "$OUT/logs"
: > "$times"
timed() {
  local name="$1"; shift
  echo ">> $name: $*"
  local status=0
  /usr/bin/time -f "$name %e %U %S" -a -o "$times" "$@" > "$OUT/logs/$name.log" 2>&1 || status=$?
  if [[ $status != 0 ]]; then
    echo "   $name failed (exit status $status); last lines of $OUT/logs/$name.log:" >&2
    tail -5 "$OUT/logs/$name.log" | sed 's/^/     /' >&2
    return 1
  fi
}

# ---- ours ------------------------------------------------------------------------------
ours=(selas_robotics selas_dense sgbm)
declare -A ours_args=([selas_robotics]="--matcher s-elas --preset robotics --mesh $MESH" [selas_dense]="--matcher s-elas --preset dense"
                      [sgbm]="--matcher sgbm")
for m in "${ours[@]}"; do
  # shellcheck disable=SC2086  # the options are meant to split
  timed "ours_$m" "$bench" --data "$DATA" --output "$OUT/$m" --threads "$THREADS" ${ours_args[$m]}
  grep -E "^(ring|view .* same pose|\[pair|cross-check|fused|TSDF mesh|Poisson mesh)" "$OUT/logs/ours_$m.log" | sed 's/^/   /'
done

# ---- COLMAP ----------------------------------------------------------------------------
colmap_ok=0
if ! command -v colmap > /dev/null; then
  echo
  echo "COLMAP is not installed: sudo apt-get install colmap   (then rerun this script)"
else
  colmap_ok=1
  ws="$OUT/colmap"
  rm -rf "$ws"
  mkdir -p "$ws/images" "$ws/sparse" "$ws/aligned"
  ln -s "$DATA"/templeSR*.png "$ws/images/"
  # K of the first view (all views share it): "fx,fy,cx,cy" for PINHOLE.
  cam_params="$(awk 'NR == 2 { printf "%s,%s,%s,%s", $2, $6, $4, $7 }' "$DATA/templeSR_par.txt")"
  # Camera centres C = -R^T t ("name X Y Z"), R row-major in fields 11-19, t in 20-22.
  awk 'NR > 1 && NF == 22 {
         for (i = 0; i < 9; ++i) R[i] = $(11 + i);
         for (i = 0; i < 3; ++i) t[i] = $(20 + i);
         printf "%s %.9f %.9f %.9f\n", $1, -(R[0]*t[0] + R[3]*t[1] + R[6]*t[2]),
                -(R[1]*t[0] + R[4]*t[1] + R[7]*t[2]), -(R[2]*t[0] + R[5]*t[1] + R[8]*t[2]) }' \
      "$DATA/templeSR_par.txt" > "$ws/ref_images.txt"
  nt=$([[ "$THREADS" -gt 0 ]] && echo "$THREADS" || echo -1)
  db="$ws/database.db"
  timed colmap_feature_extractor colmap feature_extractor --database_path "$db" --image_path "$ws/images" \
    --ImageReader.single_camera 1 --ImageReader.camera_model PINHOLE --ImageReader.camera_params "$cam_params" \
    --SiftExtraction.use_gpu 0 --SiftExtraction.num_threads "$nt"
  timed colmap_exhaustive_matcher colmap exhaustive_matcher --database_path "$db" \
    --SiftMatching.use_gpu 0 --SiftMatching.num_threads "$nt"
  timed colmap_mapper colmap mapper --database_path "$db" --image_path "$ws/images" --output_path "$ws/sparse" \
    --Mapper.num_threads "$nt" --Mapper.ba_refine_focal_length 0 --Mapper.ba_refine_principal_point 0 \
    --Mapper.ba_refine_extra_params 0
  model="$ws/sparse/0"
  [[ -f "$model/points3D.bin" ]] || { echo "COLMAP mapper produced no model in $ws/sparse" >&2; exit 1; }
  # Robust similarity from the registered images' centres to the calibrated ones (metres).
  timed colmap_model_aligner colmap model_aligner --input_path "$model" --output_path "$ws/aligned" \
    --ref_images_path "$ws/ref_images.txt" --ref_is_gps 0 --alignment_type custom \
    --robust_alignment 1 --robust_alignment_max_error 0.005
  timed colmap_model_converter colmap model_converter --input_path "$ws/aligned" \
    --output_path "$ws/sparse_aligned.ply" --output_type PLY
  # The text model too: its tracks tell the evaluation which views see each point.
  mkdir -p "$ws/aligned_txt"
  colmap model_converter --input_path "$ws/aligned" --output_path "$ws/aligned_txt" --output_type TXT \
    > "$OUT/logs/colmap_model_converter_txt.log" 2>&1
  colmap model_analyzer --path "$ws/aligned" > "$OUT/logs/colmap_model_analyzer.log" 2>&1 || true
  grep -E "Registered images|Points|Observations|Mean reprojection error" "$OUT/logs/colmap_model_analyzer.log" | sed 's/^.*\] /   /' || true
  grep -iE "alignment error|Discarding|residual" "$OUT/logs/colmap_model_aligner.log" | head -5 | sed 's/^/   /' || true

  # Second COLMAP cloud: the same matches triangulated with the calibrated poses
  # (point_triangulator keeps the poses fixed), so no alignment error enters and every view
  # takes part. The known model needs the database's image and camera ids.
  known="$ws/known_poses"
  mkdir -p "$known" "$ws/triangulated" "$ws/triangulated_txt"
  python3 - "$db" "$DATA/templeSR_par.txt" "$known" <<'PY'
import math, sqlite3, sys
db, par, out = sys.argv[1:]
rows = [l.split() for l in open(par).read().splitlines()[1:] if len(l.split()) == 22]
pose = {r[0]: [float(v) for v in r[1:]] for r in rows}

def quaternion(R):  # rotation matrix -> (w, x, y, z), Shepperd's method
    t = R[0][0] + R[1][1] + R[2][2]
    if t > 0:
        s = 2 * math.sqrt(t + 1)
        return s / 4, (R[2][1] - R[1][2]) / s, (R[0][2] - R[2][0]) / s, (R[1][0] - R[0][1]) / s
    if R[0][0] > R[1][1] and R[0][0] > R[2][2]:
        s = 2 * math.sqrt(1 + R[0][0] - R[1][1] - R[2][2])
        return (R[2][1] - R[1][2]) / s, s / 4, (R[0][1] + R[1][0]) / s, (R[0][2] + R[2][0]) / s
    if R[1][1] > R[2][2]:
        s = 2 * math.sqrt(1 + R[1][1] - R[0][0] - R[2][2])
        return (R[0][2] - R[2][0]) / s, (R[0][1] + R[1][0]) / s, s / 4, (R[1][2] + R[2][1]) / s
    s = 2 * math.sqrt(1 + R[2][2] - R[0][0] - R[1][1])
    return (R[1][0] - R[0][1]) / s, (R[0][2] + R[2][0]) / s, (R[1][2] + R[2][1]) / s, s / 4

con = sqlite3.connect(db)
with open(f"{out}/cameras.txt", "w") as f:
    for cam, w, h in con.execute("SELECT camera_id, width, height FROM cameras"):
        k = next(iter(pose.values()))
        f.write(f"{cam} PINHOLE {w} {h} {k[0]!r} {k[4]!r} {k[2]!r} {k[5]!r}\n")
with open(f"{out}/images.txt", "w") as f:
    for image, name, cam in con.execute("SELECT image_id, name, camera_id FROM images"):
        v = pose[name]
        R = [v[9:12], v[12:15], v[15:18]]
        q = quaternion(R)
        f.write(f"{image} {q[0]!r} {q[1]!r} {q[2]!r} {q[3]!r} {v[18]!r} {v[19]!r} {v[20]!r} {cam} {name}\n\n")
open(f"{out}/points3D.txt", "w").close()
PY
  timed colmap_point_triangulator colmap point_triangulator --database_path "$db" --image_path "$ws/images" \
    --input_path "$known" --output_path "$ws/triangulated" --Mapper.ba_refine_focal_length 0 \
    --Mapper.ba_refine_principal_point 0 --Mapper.ba_refine_extra_params 0
  colmap model_converter --input_path "$ws/triangulated" --output_path "$ws/triangulated_txt" --output_type TXT \
    > "$OUT/logs/colmap_model_converter_triangulated.log" 2>&1
  colmap model_analyzer --path "$ws/triangulated" > "$OUT/logs/colmap_model_analyzer_triangulated.log" 2>&1 || true

  # Dense: undistortion runs on the CPU, patch_match_stereo needs a CUDA build.
  dense_note="sparse (patch_match_stereo not run)"
  if timed colmap_image_undistorter colmap image_undistorter --image_path "$ws/images" --input_path "$ws/aligned" \
       --output_path "$ws/dense" --output_type COLMAP; then
    if timed colmap_patch_match_stereo colmap patch_match_stereo --workspace_path "$ws/dense" \
         --PatchMatchStereo.geom_consistency 1 \
       && timed colmap_stereo_fusion colmap stereo_fusion --workspace_path "$ws/dense" \
         --output_path "$ws/dense_fused.ply"; then
      dense_note="dense"
    else
      dense_note="sparse: patch_match_stereo refused: $(grep -m1 -iE "error|cuda" "$OUT/logs/colmap_patch_match_stereo.log" || echo "see logs")"
    fi
  fi
  echo "   COLMAP dense: $dense_note"

  colmap_ply="$ws/aligned_txt"
  colmap_label="colmap sparse"
  if [[ -f "$ws/dense_fused.ply" ]]; then colmap_ply="$ws/dense_fused.ply"; colmap_label="colmap dense"; fi
  # Scored with S-ELAS (robotics) as the reference cloud, then COLMAP's points -> each of ours.
  timed eval_colmap "$bench" --data "$DATA" --colmap-ply "$colmap_ply" --label "$colmap_label" \
    --reference-ply "$OUT/selas_robotics/fused.ply" --output "$OUT/colmap_eval" --threads "$THREADS"
  timed eval_colmap_triangulated "$bench" --data "$DATA" --colmap-ply "$ws/triangulated_txt" \
    --label "colmap known poses" --reference-ply "$OUT/selas_robotics/fused.ply" \
    --output "$OUT/colmap_triangulated_eval" --threads "$THREADS"
  for m in "${ours[@]}"; do
    timed "eval_colmap_to_$m" "$bench" --data "$DATA" --colmap-ply "$colmap_ply" --label "$colmap_label -> $m" \
      --reference-ply "$OUT/$m/fused.ply" --output "$OUT/colmap_to_$m" --threads "$THREADS"
    timed "eval_colmap_triangulated_to_$m" "$bench" --data "$DATA" --colmap-ply "$ws/triangulated_txt" \
      --label "colmap known poses -> $m" --reference-ply "$OUT/$m/fused.ply" \
      --output "$OUT/colmap_triangulated_to_$m" --threads "$THREADS"
  done
fi

# ---- tables ----------------------------------------------------------------------------
echo
echo "## Timings (wall / CPU s, from /usr/bin/time; CPU = user + sys)"
echo
echo "| step | wall s | CPU s |"
echo "|---|---:|---:|"
# (/usr/bin/time also writes "Command exited with non-zero status N" lines for failed steps.)
awk 'NF == 4 && $1 != "Command" { printf "| %s | %.2f | %.2f |\n", $1, $2, $3 + $4 }' "$times"

# Fields of summary.csv, by name.
field() { awk -F, -v col="$2" 'NR == 1 { for (i = 1; i <= NF; ++i) if ($i == col) c = i } NR == 2 { print $c }' "$1"; }
fmt() { awk -v v="$1" -v d="$2" 'BEGIN { if (v == "" || v == "nan" || v == "-nan") print "n/a"; else printf "%.*f", d, v }'; }
step_time() { awk -v pat="$1" 'NF == 4 && $1 ~ pat { w += $2; c += $3 + $4 } END { printf "%.2f %.2f\n", w, c }' "$times"; }

echo
echo "## templeSparseRing: $(find "$DATA" -maxdepth 1 -name 'templeSR*.png' | wc -l) views, no GT surface: coverage = silhouette completeness proxy, consistency = accuracy proxy"
echo
echo "| method | points | coverage % | front coverage % | hull out % | consistency median / p90 mm | colour MAD | wall s | CPU s |"
echo "|---|---:|---:|---:|---:|---:|---:|---:|---:|"
row() {  # summary.csv, consistency column prefix, wall, cpu
  local s="$1" p="$2"
  printf "| %s | %s | %s | %s | %s | %s / %s | %s | %s | %s |\n" "$(field "$s" method)" "$(field "$s" points)" \
    "$(fmt "$(field "$s" coverage_pct)" 1)" "$(fmt "$(field "$s" front_coverage_pct)" 1)" "$(fmt "$(field "$s" hull_outside_pct)" 2)" \
    "$(fmt "$(field "$s" "${p}_median_mm")" 3)" "$(fmt "$(field "$s" "${p}_p90_mm")" 3)" "$(fmt "$(field "$s" colour_mad)" 1)" "$3" "$4"
}
for m in "${ours[@]}"; do
  # Pipeline time as measured inside the program (evaluation excluded).
  s="$OUT/$m/summary.csv"
  row "$s" consistency "$(fmt "$(field "$s" wall_s)" 2)" "$(fmt "$(field "$s" cpu_s)" 2)"
done
if [[ $colmap_ok == 1 ]]; then
  # COLMAP's time: the steps that made the evaluated cloud (a refused patch_match_stereo is not counted).
  steps='^colmap_(feature_extractor|exhaustive_matcher|mapper|model_aligner|model_converter)$'
  [[ $dense_note == dense ]] && steps='^colmap_(feature_extractor|exhaustive_matcher|mapper|model_aligner|image_undistorter|patch_match_stereo|stereo_fusion)$'
  read -r cw cc < <(step_time "$steps")
  row "$OUT/colmap_eval/summary.csv" reference "$cw" "$cc"
  read -r tw tc < <(step_time '^colmap_(feature_extractor|exhaustive_matcher|point_triangulator)$')
  row "$OUT/colmap_triangulated_eval/summary.csv" reference "$tw" "$tc"
  echo
  echo "Ours: consistency = each pair cloud's distance to the other pairs' clouds (leave one pair out)."
  echo "COLMAP ($dense_note): consistency = distance of its points to the S-ELAS robotics fused cloud;"
  echo "colour MAD over each point's track (ours: z-buffer + normal visibility); time = sum of its steps."
  echo "'colmap sparse' = mapper + model_aligner; 'known poses' = point_triangulator with the calibrated poses."
  for log in colmap_model_analyzer colmap_model_analyzer_triangulated; do
    echo "$log: $(grep -E "Registered images|Points:|Mean reprojection error" "$OUT/logs/$log.log" | sed 's/^.*\] //' | paste -sd, -)"
  done
  echo "model_aligner: $(grep -m1 "Alignment error" "$OUT/logs/colmap_model_aligner.log" | sed 's/^.*=> //')"
  echo
  echo "### COLMAP's points -> nearest point of our clouds (independent SfM triangulations as a check of our surfaces)"
  echo
  echo "| our cloud | mapper+aligner: median / p90 mm | beyond 5 mm % | known poses: median / p90 mm | beyond 5 mm % |"
  echo "|---|---:|---:|---:|---:|"
  for m in "${ours[@]}"; do
    s="$OUT/colmap_to_$m/summary.csv" t="$OUT/colmap_triangulated_to_$m/summary.csv"
    printf "| %s | %s / %s | %s | %s / %s | %s |\n" "$m" \
      "$(fmt "$(field "$s" reference_median_mm)" 3)" "$(fmt "$(field "$s" reference_p90_mm)" 3)" "$(fmt "$(field "$s" reference_capped_pct)" 1)" \
      "$(fmt "$(field "$t" reference_median_mm)" 3)" "$(fmt "$(field "$t" reference_p90_mm)" 3)" "$(fmt "$(field "$t" reference_capped_pct)" 1)"
  done
fi
echo
echo "outputs in $OUT (fused.ply, previews, CSVs per method; logs/)"
