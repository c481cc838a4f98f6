#!/usr/bin/env bash
# The boxpush node set as plain background processes: what `boxpush launch` does, for a
# machine (or a login node, or a container) where you would rather read a shell script.
#
# Usage: launch_scripts/launch.sh --weights DIR [--config FILE] [--team N] [--episodes E]
#          [--seed S] [--domain-id D] [--mode greedy|train] [--record] [--no-analyst]
#          [--manual-agent ID]... [--out DIR]
#
# Starts (in this order) `boxpush record` (with --record), `boxpush analyst` (unless
# --no-analyst), one `boxpush agent --id I` per team member and `boxpush world`, each in
# the background with its output in OUT/logs/<node>.log (agents also write
# OUT/logs/agent_<i>.node.log); the world's step log goes to OUT/steps.csv and the bag to
# OUT/bag. When the world has run its episodes, the rest are stopped with SIGINT.
#
# Ctrl-C (SIGINT) or SIGTERM to this script is forwarded, as SIGINT, to every node; each
# gets 10 s to finish (bags, logs) before SIGKILL. Exit status: 0 when every node stopped
# cleanly, 1 when a node exited on its own with an error or died from a signal (the script
# names it and its log, and stops the rest), 2 for bad arguments.
#
# The boxpush executable: $BOXPUSH if set, else `boxpush` on PATH, else this checkout's
# target/release/boxpush (build it with scripts/boxpush --help).
set -uo pipefail

GRACE_S=10
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"

usage() {
  sed -n '5,7p' "${BASH_SOURCE[0]}" | sed 's/^# \{0,1\}//' >&2
  exit 2
}
die() {
  echo "launch.sh: $*" >&2
  exit 2
}

config="" team="" weights="" episodes=10 seed=0 domain="${ROS_DOMAIN_ID:-0}" mode=greedy
record=0 analyst=1 out="" manual=()
while [ $# -gt 0 ]; do
  case "$1" in
    --config) config="${2:?}"; shift 2 ;;
    --team) team="${2:?}"; shift 2 ;;
    --weights) weights="${2:?}"; shift 2 ;;
    --episodes) episodes="${2:?}"; shift 2 ;;
    --seed) seed="${2:?}"; shift 2 ;;
    --domain-id) domain="${2:?}"; shift 2 ;;
    --mode) mode="${2:?}"; shift 2 ;;
    --record) record=1; shift ;;
    --no-analyst) analyst=0; shift ;;
    --manual-agent) manual+=("${2:?}"); shift 2 ;;
    --out) out="${2:?}"; shift 2 ;;
    -h|--help) usage ;;
    *) echo "launch.sh: unknown argument $1" >&2; usage ;;
  esac
done

if [ -n "${BOXPUSH:-}" ]; then
  boxpush="$BOXPUSH"
elif command -v boxpush >/dev/null 2>&1; then
  boxpush="$(command -v boxpush)"
else
  boxpush="$here/../target/release/boxpush"
fi
[ -x "$boxpush" ] || die "no boxpush executable at $boxpush (set BOXPUSH)"

is_uint() { [[ "$1" =~ ^[0-9]+$ ]]; }
case "$mode" in greedy|train) ;; *) die "--mode must be greedy or train, got $mode" ;; esac
if [ "$mode" = greedy ] && [ -z "$weights" ]; then
  die "greedy mode needs --weights DIR (a \`boxpush train\` run folder)"
fi
if [ -z "$config" ]; then
  if [ -n "$weights" ]; then config="$weights/config.yaml"; else config="$here/../config/strong.yaml"; fi
fi
[ -f "$config" ] || die "no config file at $config"
if [ -z "$team" ]; then
  # The config's trainer.team_size, as boxpush launch defaults to.
  team="$(sed -n 's/^ *team_size: *\([0-9]*\).*/\1/p' "$config" | head -n 1)"
fi
is_uint "$team" && [ "$team" -ge 1 ] || die "--team must be a positive integer, got '$team'"
is_uint "$episodes" || die "--episodes must be a non-negative integer, got $episodes"
is_uint "$seed" || die "--seed must be a non-negative integer, got $seed"
is_uint "$domain" && [ "$domain" -le 232 ] || die "--domain-id must be from 0 to 232, got $domain"
for id in "${manual[@]+"${manual[@]}"}"; do
  is_uint "$id" && [ "$id" -lt "$team" ] || die "--manual-agent $id is not in the team of $team"
done
if [ "$mode" = greedy ]; then
  for ((i = 0; i < team; i++)); do
    [ -f "$weights/agent_$i.safetensors" ] || die "$weights/agent_$i.safetensors is missing"
  done
fi
if [ -z "$out" ]; then
  out="runs/launch/$(basename "${config%.*}")__$(date +%s)"
fi
logs="$out/logs"
mkdir -p "$logs" || die "cannot create $logs"

names=() pids=() statuses=()
# Background jobs of a script start with SIGINT ignored, but every boxpush node installs its
# own SIGINT and SIGTERM handlers at start-up, so the SIGINT forwarded below stops it. A
# terminal's Ctrl-C reaches the nodes directly too (they share this script's process
# group); a node stops at the first SIGINT and ignores the second.
start() {
  local name="$1"; shift
  "$boxpush" "$@" </dev/null >"$logs/$name.log" 2>&1 &
  names+=("$name") pids+=($!) statuses+=("")
}

common=(--config "$config" --team "$team" --domain-id "$domain")
if [ "$record" = 1 ]; then
  start recorder record --out "$out/bag" --domain-id "$domain"
fi
if [ "$analyst" = 1 ]; then
  start analyst analyst "${common[@]}" --out-dir "$out/analyst"
fi
for ((i = 0; i < team; i++)); do
  agent=(agent --id "$i" "${common[@]}" --mode "$mode" --seed "$seed"
    --log-file "$logs/agent_$i.node.log")
  [ -n "$weights" ] && agent+=(--weights "$weights")
  if [[ " ${manual[*]+"${manual[*]}"} " == *" $i "* ]]; then
    echo "launch.sh: agent $i is yours to start; run:" >&2
    echo "  $boxpush ${agent[*]}" >&2
    continue
  fi
  start "agent_$i" "${agent[@]}"
done
start world world "${common[@]}" --episodes "$episodes" --seed "$seed" --step-log "$out/steps.csv"
world=$((${#pids[@]} - 1))
echo "launch.sh: ${#pids[@]} nodes on ROS domain $domain; logs in $logs" >&2

stop_reason=""
trap 'stop_reason=SIGINT' INT
trap 'stop_reason=SIGTERM' TERM

describe() { # exit status -> words
  if [ "$1" -gt 128 ]; then echo "signal $(($1 - 128))"; else echo "exit status $1"; fi
}

# Records the status of node $1 if it has exited; true if it has.
reap() {
  local i="$1"
  [ -n "${statuses[$i]}" ] && return 0
  kill -0 "${pids[$i]}" 2>/dev/null && return 1
  wait "${pids[$i]}"
  statuses[i]=$?
  return 0
}

failure=""
while [ -z "$stop_reason" ]; do
  for i in "${!pids[@]}"; do
    if reap "$i"; then
      if [ "$i" = "$world" ] && [ "${statuses[$i]}" = 0 ]; then
        stop_reason="world done"
      else
        failure="${names[$i]} stopped unexpectedly ($(describe "${statuses[$i]}")); see $logs/${names[$i]}.log"
        stop_reason="failure"
      fi
      break
    fi
  done
  [ -n "$stop_reason" ] || sleep 0.1
done
case "$stop_reason" in
  SIGINT|SIGTERM) echo "launch.sh: $stop_reason: stopping every node" >&2 ;;
  failure) echo "launch.sh: $failure" >&2 ;;
esac

# Stop the rest: SIGINT, then SIGKILL after the grace period.
trap '' INT TERM
for i in "${!pids[@]}"; do
  reap "$i" || kill -INT "${pids[$i]}" 2>/dev/null
done
deadline=$((SECONDS + GRACE_S))
for i in "${!pids[@]}"; do
  until reap "$i"; do
    if [ "$SECONDS" -ge "$deadline" ]; then
      echo "launch.sh: ${names[$i]} did not stop within ${GRACE_S} s of SIGINT; killing it" >&2
      kill -KILL "${pids[$i]}" 2>/dev/null
    fi
    sleep 0.05
  done
done

unclean=()
for i in "${!pids[@]}"; do
  if [ "${statuses[$i]}" != 0 ]; then
    unclean+=("${names[$i]} ($(describe "${statuses[$i]}"); see $logs/${names[$i]}.log)")
  fi
done
if [ -n "$failure" ]; then
  exit 1
elif [ ${#unclean[@]} -gt 0 ]; then
  echo "launch.sh: nodes that did not stop cleanly: ${unclean[*]}" >&2
  exit 1
fi
echo "launch.sh: all ${#pids[@]} nodes stopped cleanly; outputs in $out"
exit 0
