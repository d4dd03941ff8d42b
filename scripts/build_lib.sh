# Shared by the experiment scripts (source it): `mood ARGS...` runs $MOOD on one torch thread (niced by
# $NICE), and `build FILE CMD...` runs CMD unless FILE exists, so a rerun skips finished files.
export OMP_NUM_THREADS=1
mood() { nice -n "${NICE:-0}" $MOOD --threads 1 "$@"; }
build() {
  local file=$1; shift
  if [[ -e $file ]]; then return; fi
  echo "[$(date +%H:%M:%S)] $file" >&2
  "$@"
}
