#!/usr/bin/env bash
# Times three debug builds of the workspace (`cargo build --workspace --all-features`) in a checkout whose
# target/ already holds a full build: after an edit in src/eval/report.rs, after an edit in
# src/cli/eval.rs (each a function appended, then the file restored), and with every workspace crate's
# own artifacts removed (the dependencies stay built). docs/performance.md, "Build times".
#
#   bash scripts/measure-build.sh [CHECKOUT]      (default: this repository)
set -euo pipefail
cd "${1:-$(dirname "$0")/..}"
[ -f .venv/diverlink.env ] && source .venv/diverlink.env
build() { /usr/bin/time -f "%e s wall, %U s user, %S s sys" cargo build -q --workspace --all-features 2>&1 | tail -1; }
build >/dev/null 2>&1 || true
for f in src/eval/report.rs src/cli/eval.rs; do
  saved=$(mktemp)
  cp "$f" "$saved"
  printf '\n#[allow(dead_code)]\nfn edit_probe() -> u32 {\n    %s\n}\n' "$RANDOM" >> "$f"
  echo "edit $f: $(build)"
  cp "$saved" "$f" && rm -f "$saved"
done
build >/dev/null 2>&1 || true
pkgs=$(cargo metadata --no-deps --format-version 1 |
  python3 -c 'import json,sys; print(" ".join("-p " + p["name"] for p in json.load(sys.stdin)["packages"]))')
# shellcheck disable=SC2086
cargo clean -q $pkgs
echo "workspace crates from clean: $(build)"
echo "load: $(cut -d' ' -f1-3 /proc/loadavg)"
