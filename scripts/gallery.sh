#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Builds the example scenes of data/scenes/ with build/bin/lskit and renders the gallery pictures
# into docs/gallery/, then writes docs/gallery.md embedding them (with the commands that made them).
#
#   scripts/gallery.sh            # after building lskit (cmake --build build --target lskit_cli)
#   LSKIT=path/to/lskit SIZE=640x480 scripts/gallery.sh
#
# The pictures are deterministic: the same lskit and scenes give the same PNG bytes.
set -euo pipefail
cd "$(dirname "$0")/.."
LSKIT=${LSKIT:-build/bin/lskit}
SIZE=${SIZE:-480x360}
OUT=docs/gallery
[ -x "$LSKIT" ] || { echo "gallery.sh: $LSKIT not found; build it first (cmake --build build --target lskit_cli)" >&2; exit 1; }

work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
mkdir -p "$OUT"
md="$work/gallery.md"

cat >"$md" <<'HEAD'
# Gallery

Pictures made by `scripts/gallery.sh` from the example scenes in `data/scenes/`: each scene is built
with `lskit build` and ray-traced with `lskit render` (OpenVDB's level-set ray intersector, 2×2 rays
per pixel). Colours are the surface normal (RGB = (n + 1)/2) unless stated; z is up.

HEAD

# vdb SCENE: builds data/scenes/SCENE.json once into the scratch directory.
vdb() {
    [ -f "$work/$1.vdb" ] || "$LSKIT" build "data/scenes/$1.json" -o "$work/$1.vdb" -q
}

# pic NAME SCENE "CAPTION" [render options...]: renders docs/gallery/NAME.png and adds it to the page.
pic() {
    local name=$1 scene=$2 caption=$3
    shift 3
    vdb "$scene"
    "$LSKIT" render "$work/$scene.vdb" -o "$OUT/$name.png" --size "$SIZE" -q "$@"
    echo "$OUT/$name.png"
    {
        echo "### $caption"
        echo
        echo "![$caption](gallery/$name.png)"
        echo
        echo '```sh'
        echo "lskit build data/scenes/$scene.json -o $scene.vdb"
        echo "lskit render $scene.vdb -o $name.png --size $SIZE${*:+ $*}"
        echo '```'
        echo
    } >>"$md"
}

echo "## CSG of two spheres" >>"$md"; echo >>"$md"
pic spheres_union spheres_union "Union (spheres_union)" --view iso
pic spheres_intersection spheres_intersection "Intersection (spheres_intersection)" --view iso
pic spheres_difference spheres_difference "Difference (spheres_difference)" --view iso

echo "## Classic CSG" >>"$md"; echo >>"$md"
pic classic_csg classic_csg "Rounded box ∩ sphere − three cylinders (classic_csg)" --view iso

echo "## Quadrics" >>"$md"; echo >>"$md"
pic quadric_gallery quadric_gallery "The quadric gallery (quadric_gallery), each clipped by a box" --view iso
pic quadric_gallery_top quadric_gallery "The quadric gallery from the top" --view top

echo "## Level-set operations" >>"$md"; echo >>"$md"
pic bracket bracket "A bracket (bracket): the closing (r = 0.08) of a plate and a cylinder, shelled (wall 0.06), cut open at y = 0" --view iso

echo "## Curvature" >>"$md"; echo >>"$md"
pic classic_csg_mean_curvature classic_csg \
    "Mean curvature of classic_csg, hsv over the lab's range [−6, 250] (computed from the level set)" \
    --color mean_curvature --colormap hsv --range -6,250
pic smooth_blend_mean_curvature smooth_blend \
    "Mean curvature of smooth_blend, coolwarm over the 2–98 % range at the surface" \
    --color mean_curvature --colormap coolwarm --view iso
pic spheres_union_gradient spheres_union \
    "Gradient arrows on spheres_union (gradient computed from the level set)" \
    --color none --arrows gradient --view iso

echo "## Spheres from points" >>"$md"; echo >>"$md"
pic scatter scatter "5,000 spheres from a binary PLY point file with per-point pscale (scatter)" --view iso

echo "## Patterns and profiles" >>"$md"; echo >>"$md"
pic lattice lattice "A lattice (lattice): a 6×6×3 repeat of a joint of three rounded bars and a sphere, mirrored in z" --view iso
pic revolved_vase revolved_vase "Revolved profiles (revolved_vase): a polygon crossing the axis, and a rounded rectangle off it" --view iso
pic extruded_profile extruded_profile "Extruded profiles (extruded_profile): an ellipse minus a triangle, and a radial repeat of a rounded bar" --view iso

echo "## Warps" >>"$md"; echo >>"$md"
pic twisted_column twisted_column "A twisted column (twisted_column): a fluted column twisted by 90° over its height, redistanced to exact distances" --view iso
pic bent_pipe bent_pipe "A bent pipe (bent_pipe): an extruded ring with revolved flanges, bent by about 90° (radius 0.9)" --view iso

mv "$md" docs/gallery.md
echo docs/gallery.md
