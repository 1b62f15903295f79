# Shared by the experiment scripts (source it after setting R, the runs folder).
# T CMD...: run CMD and append its wall time to $R/times.txt (where GNU time is installed)
T() {
  if [ -x /usr/bin/time ]; then /usr/bin/time -f "%e s $*" -a -o "$R/times.txt" "$@"; else "$@"; fi
}

# trained RUN: true when RUN's saved policy is its training's last step. A training saves
# its policy at every checkpoint, so a run stopped half-way has a policy too: it is not trained.
trained() {
  python - "$1/policy/policy.json" 2>/dev/null <<'PY'
import json, sys
d = json.load(open(sys.argv[1]))
sys.exit(0 if int(d.get("step", 0)) >= int(d.get("train_steps_total", 1)) else 1)
PY
}

# train_run RUN ARGS...: `dpkit train ARGS --out RUN` unless RUN is trained; a run stopped
# half-way goes on exactly where its last checkpoint left it (`dpkit train --resume RUN`).
train_run() {
  local run=$1; shift
  if trained "$run"; then return 0; fi
  if [ -f "$run/train_state/state.json" ]; then
    T dpkit train --resume "$run" --progress false
  else
    T dpkit train "$@" --out "$run"
  fi
}
