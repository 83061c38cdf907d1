#!/usr/bin/env bash
# Runs shipped recipes with two builds of usn and checks that their trials.jsonl numbers are
# bit-identical (every field the two records share, except the wall-clock `seconds`).
#
#   scripts/compare-runs.sh OLD_USN NEW_USN [recipe.toml ...]
#
# OLD_USN / NEW_USN: two `usn` binaries (e.g. a release build of the previous commit, copied
# aside, and `target/release/usn`). Without recipes, every recipe in examples/recipes/ that
# `NEW_USN run` accepts is compared; gymnasium recipes need binaries built with `--features
# gym` and the venv (`VIRTUAL_ENV`). Each binary gets its own output and cache folders under
# $COMPARE_DIR (default: a temporary folder), so neither reads what the other wrote.
set -euo pipefail
cd "$(dirname "$0")/.."
[ $# -ge 2 ] || { sed -n 2,11p "$0"; exit 2; }
old=$(realpath "$1"); new=$(realpath "$2"); shift 2
work=${COMPARE_DIR:-$(mktemp -d)}
recipes=("$@")
if [ ${#recipes[@]} -eq 0 ]; then
    for r in examples/recipes/*.toml; do
        "$new" validate "$r" >/dev/null 2>&1 && recipes+=("$r") || echo "skip $r (not runnable by this build)"
    done
fi
status=0
for r in "${recipes[@]}"; do
    name=$(basename "$r" .toml)
    for side in old new; do
        bin=$old; [ $side = new ] && bin=$new
        mkdir -p "$work/$side"
        sed -E "s#^output = .*#output = \"$work/$side/$name\"#" "$r" > "$work/$side/$name.toml"
        USN_CACHE_DIR="$work/$side-cache" "$bin" run --no-progress "$work/$side/$name.toml" > "$work/$side/$name.log" 2>&1 \
            || { echo "FAIL $name: $side build failed (see $work/$side/$name.log)"; status=1; continue 2; }
    done
    if python3 scripts/compare_trials.py "$work/old/$name/trials.jsonl" "$work/new/$name/trials.jsonl"; then
        echo "same $name"
    else
        echo "DIFF $name"; status=1
    fi
done
exit $status
