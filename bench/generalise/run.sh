#!/usr/bin/env bash
# Physics-randomised evaluation of doorwatch (issue 14) on tools/indsim's variant family:
# per variant, a training set and standard / incipient / unknown-fault / estimation sets
# (the protocol of bench/pipeline/acceptance.sh), doorwatch train + evaluate + estimate,
# and the plain LIF + LS reference (lif_reference.py). Writes the summary to
# docs/generalise.md (full runs) or prints it (--quick).
#
#   bench/generalise/run.sh [--variants N] [--first S] [--budget-min M] [--work DIR]
#   bench/generalise/run.sh --quick            # 2 variants, tiny sets (the test-suite version)
#   bench/generalise/run.sh --simulator doorwatch   # doorwatch's own simulator's variants
#                                              # (bench/generalise/dwsim.py; docs/generalise-doorwatch.md)
#
# Defaults: 20 variants from seed 1, work folder /tmp/doorwatch-generalise (datasets and
# results.jsonl are reused by a second run). Environment: DOORWATCH (binary; default:
# cargo build --release), DOORWATCH_PYTHON.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
py="${DOORWATCH_PYTHON:-$root/.venv/bin/python}"
[ -x "$py" ] || { echo "no Python at $py: set DOORWATCH_PYTHON or make .venv (see DEVELOPERS.md)" >&2; exit 2; }
given="$*"
work=/tmp/doorwatch-generalise
quick=0
sim=indsim
args=()
while [ $# -gt 0 ]; do
  case "$1" in
    --work) work="$2"; shift 2 ;;
    --quick) quick=1; args+=("--quick"); shift ;;
    --variants|--first|--budget-min|--min-variants|--jobs) args+=("$1" "$2"); shift 2 ;;
    --simulator) sim="$2"; args+=("$1" "$2"); shift 2 ;;
    -h|--help) sed -n '2,14p' "$0"; exit 0 ;;
    *) echo "run.sh: unknown option $1 (see --help)" >&2; exit 2 ;;
  esac
done
if [ -z "${DOORWATCH:-}" ]; then
  export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$root/target}"
  cargo build --release -q -p doorwatch-cli --manifest-path "$root/Cargo.toml"
  DOORWATCH="$CARGO_TARGET_DIR/release/doorwatch"
fi
export OPENBLAS_NUM_THREADS=1
[ "$sim" = indsim ] || work="$work-$sim"
[ $quick = 1 ] && work="$work-quick"
doc="$root/docs/generalise.md"
[ "$sim" = indsim ] || doc="$root/docs/generalise-$sim.md"
md=()
[ $quick = 0 ] && md=(--markdown "$doc")
exec "$py" "$here/generalise.py" --doorwatch "$DOORWATCH" --python "$py" --work "$work" \
  --command "bench/generalise/run.sh $given" "${args[@]}" "${md[@]}"
