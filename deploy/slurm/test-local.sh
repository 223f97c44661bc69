#!/usr/bin/env bash
# End-to-end test of deploy/slurm/sweep.sbatch on a real one-node Slurm (docs/cluster.md).
#
#   sudo deploy/slurm/test-local.sh                                 # builds peghole --release
#   sudo PEGHOLE=target/debug/peghole deploy/slurm/test-local.sh    # or tests a built binary
#
# Stands up Slurm from Debian's packages (munge and slurm-wlm, installed if missing) in a
# temporary directory: its own munge key, munged socket, slurm.conf and cgroup.conf (the node's
# CPUs and memory as `slurmd -C` reports them), state and logs; nothing under /etc is written.
# Starts munged, slurmctld and slurmd without systemd, waits for the node to be idle, submits
# the sweep as a job array, merges the shards with `peghole sweep merge` and compares the merge
# with the unsharded sweep, every number as JSON text. Every daemon it started is stopped on
# exit. Any failure exits non-zero with the reason and the log that explains it.
#
# Needs root (apt-get, and munged runs as the `munge` user) and no other Slurm on the ports
# below. Environment: PEGHOLE (binary to test), N (runs, 8), SHARDS (array tasks, 4), SEED (3),
# SLURMCTLD_PORT (6817), SLURMD_PORT (6818), UP_TIMEOUT_S (60: daemons up, node idle),
# STALL_TIMEOUT_S (60: longest time with no array task running), RUN_TIMEOUT_S (300: the whole
# array), KEEP=1 (keep the temporary directory).
set -euo pipefail

N=${N:-8}
SHARDS=${SHARDS:-4}
SEED=${SEED:-3}
SLURMCTLD_PORT=${SLURMCTLD_PORT:-6817}
SLURMD_PORT=${SLURMD_PORT:-6818}
UP_TIMEOUT_S=${UP_TIMEOUT_S:-60}
STALL_TIMEOUT_S=${STALL_TIMEOUT_S:-60}
RUN_TIMEOUT_S=${RUN_TIMEOUT_S:-300}

REPO=$(cd "$(dirname "$0")/../.." && pwd)
SBATCH_SCRIPT=$REPO/deploy/slurm/sweep.sbatch

say() { printf 'test-local: %s\n' "$*"; }
fail() {
    printf 'test-local: FAILED: %s\n' "$*" >&2
    exit 1
}
# The last lines of a log, for a failure message.
show_log() {
    if [[ -f $1 ]]; then
        printf -- '---- %s (last 40 lines)\n' "$1" >&2
        tail -n 40 "$1" >&2
    else
        printf -- '---- %s: not written\n' "$1" >&2
    fi
}

[[ $(id -u) -eq 0 ]] || fail "run as root: it installs packages and starts munged and the Slurm daemons"

# ---- packages
missing=()
command -v munged >/dev/null || missing+=(munge)
for cmd in slurmctld slurmd sbatch; do
    command -v "$cmd" >/dev/null || { missing+=(slurm-wlm); break; }
done
command -v python3 >/dev/null || missing+=(python3)
if ((${#missing[@]})); then
    say "installing ${missing[*]}"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${missing[@]}" >/dev/null
fi
id munge >/dev/null 2>&1 || fail "the munge package made no 'munge' user"

WORK=$(mktemp -d /tmp/peghole-slurm.XXXXXX)
# Searchable by the munge user, whose own directory is inside.
chmod 755 "$WORK"
mkdir -p "$WORK/bin" "$WORK/etc" "$WORK/state" "$WORK/spool" "$WORK/log" "$WORK/out"

# ---- shutdown, whatever happens from here on
PIDS=() # slurmctld, slurmd: started in the foreground (-D) as children of this script
JOBS=() # submitted jobs, cancelled on failure so that no task outlives the test
stop_pid() {
    kill "$1" 2>/dev/null || return 0
    for _ in $(seq 100); do
        kill -0 "$1" 2>/dev/null || return 0
        sleep 0.1
    done
    kill -KILL "$1" 2>/dev/null
}
cleanup() {
    local rc=$? i
    set +e
    if ((rc != 0 && ${#JOBS[@]})); then
        scancel "${JOBS[@]}" 2>/dev/null
        for _ in $(seq 100); do
            [[ -z $(squeue -h -j "$(IFS=,; echo "${JOBS[*]}")" 2>/dev/null) ]] && break
            sleep 0.1
        done
    fi
    # slurmd before slurmctld, munged last (both Slurm daemons talk through it).
    for ((i = ${#PIDS[@]} - 1; i >= 0; i--)); do
        stop_pid "${PIDS[i]}"
    done
    [[ -f $WORK/munge/munged.pid ]] && stop_pid "$(cat "$WORK/munge/munged.pid")"
    if ((rc == 0)) && [[ -z ${KEEP:-} ]]; then
        rm -rf "$WORK"
    else
        say "kept $WORK (logs in $WORK/log)"
    fi
    exit "$rc"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

# ---- the peghole binary: one copy that every shard and the unsharded sweep run (the merge
# checks the executable's CRC, so a rebuild in between would be refused, and rightly).
if [[ -z ${PEGHOLE:-} ]]; then
    say "building peghole (cargo build --release)"
    (cd "$REPO" && cargo build --release --bin peghole)
    target_dir=$(cd "$REPO" && cargo metadata --format-version 1 --no-deps |
        python3 -c 'import json, sys; print(json.load(sys.stdin)["target_directory"])')
    PEGHOLE=$target_dir/release/peghole
fi
[[ -x $PEGHOLE ]] || fail "PEGHOLE=$PEGHOLE is not an executable"
cp "$PEGHOLE" "$WORK/bin/peghole"
BIN=$WORK/bin/peghole

# Polls `$@` until it succeeds, for at most $1 seconds; says what it waited for ($2) if not.
wait_for() {
    local timeout_s=$1 what=$2
    shift 2
    local deadline=$((SECONDS + timeout_s))
    until "$@"; do
        if ((SECONDS >= deadline)); then
            say "waited ${timeout_s}s for $what"
            return 1
        fi
        sleep 0.5
    done
}

port_free() { ! (exec 3<>"/dev/tcp/127.0.0.1/$1") 2>/dev/null; }
for port in "$SLURMCTLD_PORT" "$SLURMD_PORT"; do
    port_free "$port" || fail "port $port is in use (another Slurm?); set SLURMCTLD_PORT/SLURMD_PORT"
done

# ---- munge: a key and a daemon of this test's own
MUNGE=$WORK/munge
mkdir -p "$MUNGE"
chown munge:munge "$MUNGE"
# munged wants its socket directory searchable by all (clients connect through it); the key
# stays readable by munge alone.
chmod 755 "$MUNGE"
runuser -u munge -- mungekey --create --keyfile="$MUNGE/munge.key"
chmod 400 "$MUNGE/munge.key"
runuser -u munge -- munged --socket="$MUNGE/munge.socket" --key-file="$MUNGE/munge.key" \
    --pid-file="$MUNGE/munged.pid" --log-file="$MUNGE/munged.log" --seed-file="$MUNGE/munged.seed" ||
    { show_log "$MUNGE/munged.log"; fail "munged did not start"; }
munge_ok() { munge -n -S "$MUNGE/munge.socket" 2>/dev/null | unmunge -S "$MUNGE/munge.socket" >/dev/null 2>&1; }
wait_for "$UP_TIMEOUT_S" "munged" munge_ok || { show_log "$MUNGE/munged.log"; fail "munge does not round-trip a credential"; }
say "munged up"

# ---- slurm.conf: one node, the CPUs and memory slurmd itself detects
NODE_LINE=$(slurmd -C | head -n 1)
[[ $NODE_LINE == NodeName=* ]] || fail "slurmd -C printed no NodeName line: $NODE_LINE"
NODE=$(sed -n 's/^NodeName=\([^ ]*\).*/\1/p' <<<"$NODE_LINE")
CPUS=$(sed -n 's/.* CPUs=\([0-9]*\).*/\1/p' <<<"$NODE_LINE")
HOST=$(hostname -s)
export SLURM_CONF=$WORK/etc/slurm.conf
cat >"$SLURM_CONF" <<EOF
# Written by deploy/slurm/test-local.sh: a one-node Slurm for one test.
ClusterName=peghole-test
SlurmctldHost=$HOST(127.0.0.1)
SlurmctldPort=$SLURMCTLD_PORT
SlurmdPort=$SLURMD_PORT
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$MUNGE/munge.socket
SlurmUser=root
SlurmdUser=root
StateSaveLocation=$WORK/state
SlurmdSpoolDir=$WORK/spool
SlurmctldPidFile=$WORK/state/slurmctld.pid
SlurmdPidFile=$WORK/spool/slurmd.pid
SlurmctldLogFile=$WORK/log/slurmctld.log
SlurmdLogFile=$WORK/log/slurmd.log
# No systemd and no writable cgroup hierarchy for Slurm here: track processes by parent pid.
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
MpiDefault=none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
ReturnToService=2
MailProg=/bin/true
# Finished jobs stay visible to scontrol for this long, so the test can read their exit codes.
MinJobAge=600
$NODE_LINE NodeAddr=127.0.0.1 State=UNKNOWN
PartitionName=test Nodes=$NODE Default=YES MaxTime=INFINITE State=UP
EOF
# Slurm 22.05's slurmd loads a cgroup plugin even with proctrack/linuxproc and has no
# "disabled" one; autodetection fails on a machine whose cgroups systemd does not manage.
cat >"$WORK/etc/cgroup.conf" <<EOF
CgroupPlugin=cgroup/v1
EOF

slurmctld -D -i >"$WORK/log/slurmctld.out" 2>&1 &
PIDS+=($!)
slurmd -D >"$WORK/log/slurmd.out" 2>&1 &
PIDS+=($!)

node_idle() {
    local pid
    for pid in "${PIDS[@]}"; do
        kill -0 "$pid" 2>/dev/null || return 2
    done
    [[ $(sinfo -h -n "$NODE" -o %T 2>/dev/null) == idle ]]
}
if ! wait_for "$UP_TIMEOUT_S" "node idle" node_idle; then
    sinfo -N -l >&2 || true
    sinfo -R >&2 || true
    show_log "$WORK/log/slurmctld.log"
    show_log "$WORK/log/slurmctld.out"
    show_log "$WORK/log/slurmd.log"
    show_log "$WORK/log/slurmd.out"
    fail "node $NODE not idle within ${UP_TIMEOUT_S}s (or a daemon exited)"
fi
say "slurm up: node $NODE idle ($NODE_LINE)"

# ---- a request the node cannot meet is explained before it is submitted (docs/cluster.md)
too_many=$((CPUS + 1))
if test_out=$(cd "$WORK" && sbatch --test-only --cpus-per-task="$too_many" "$SBATCH_SCRIPT" 2>&1); then
    fail "sbatch --test-only accepted --cpus-per-task=$too_many on a $CPUS-CPU node: $test_out"
fi
say "sbatch --test-only --cpus-per-task=$too_many refuses: $test_out"
test_out=$(cd "$WORK" && sbatch --test-only "$SBATCH_SCRIPT" 2>&1) ||
    fail "sbatch --test-only refuses the default request: $test_out"
say "sbatch --test-only (the defaults): $test_out"
# Submitted all the same, such a job is accepted and pends for ever; squeue says why.
big=$(cd "$WORK" && sbatch --parsable --array=0 --cpus-per-task="$too_many" \
    --export=ALL,PEGHOLE=/bin/false "$SBATCH_SCRIPT")
big=${big%%;*}
JOBS+=("$big")
pends_for_partition() { [[ $(squeue -h -r -j "$big" -o '%T %r' 2>/dev/null) == "PENDING PartitionConfig" ]]; }
if ! wait_for "$UP_TIMEOUT_S" "reason PartitionConfig" pends_for_partition; then
    squeue -r -j "$big" -o '%i %T %r' >&2 || true
    fail "job $big (--cpus-per-task=$too_many) does not pend with reason PartitionConfig"
fi
scancel "$big"
say "submitted, --cpus-per-task=$too_many pends with reason PartitionConfig (cancelled)"

# ---- the sweep as a job array
LAST=$((SHARDS - 1))
JOBID=$(cd "$WORK" && sbatch --parsable --array=0-"$LAST" \
    --export="ALL,PEGHOLE=$BIN,N=$N,SEED=$SEED,OUT_DIR=$WORK/out" "$SBATCH_SCRIPT")
JOBID=${JOBID%%;*}
JOBS+=("$JOBID")
say "submitted array job $JOBID (tasks 0-$LAST, N=$N, seed $SEED)"

deadline=$((SECONDS + RUN_TIMEOUT_S))
last_running=$SECONDS
while :; do
    queue=$(squeue -h -r -j "$JOBID" -o '%i %T %r' 2>/dev/null) || queue=
    [[ -z $queue ]] && break
    if grep -q ' RUNNING ' <<<"$queue"; then
        last_running=$SECONDS
    fi
    if ((SECONDS - last_running > STALL_TIMEOUT_S)); then
        printf '%s\n' "$queue" >&2
        scontrol show job "$JOBID" >&2 || true
        show_log "$WORK/log/slurmctld.log"
        fail "no task of job $JOBID ran for ${STALL_TIMEOUT_S}s; the reasons are above (task, state, reason)"
    fi
    if ((SECONDS > deadline)); then
        printf '%s\n' "$queue" >&2
        for f in "$WORK"/peghole-sweep-*.log; do show_log "$f"; done
        fail "job $JOBID not finished within ${RUN_TIMEOUT_S}s"
    fi
    sleep 1
done

# Every task completed with exit code 0 (finished jobs stay in slurmctld for MinJobAge).
states=$(scontrol -o show job "$JOBID" | grep -o 'JobState=[A-Z_]* .* ExitCode=[0-9:]*' |
    sed 's/JobState=\([A-Z_]*\) .* ExitCode=\([0-9:]*\)/\1 \2/')
completed=$(grep -c '^COMPLETED 0:0$' <<<"$states" || true)
if ((completed != SHARDS)); then
    scontrol show job "$JOBID" >&2 || true
    for f in "$WORK"/peghole-sweep-*.log; do show_log "$f"; done
    fail "$completed of $SHARDS tasks of job $JOBID completed with exit code 0"
fi
say "all $SHARDS tasks completed"
for f in "$WORK"/peghole-sweep-"$JOBID"_*.log; do
    sed 's/^/  | /' "$f"
done

# ---- the merge equals the unsharded sweep
"$BIN" sweep merge "$WORK"/out/shard-*.jsonl --json >"$WORK/merged.json" 2>"$WORK/log/merge.err" ||
    { show_log "$WORK/log/merge.err"; fail "peghole sweep merge refused the shards"; }
"$BIN" sweep --sim --n "$N" --seed "$SEED" --json >"$WORK/full.json" 2>"$WORK/log/full.err" ||
    { show_log "$WORK/log/full.err"; fail "the unsharded sweep failed"; }
# Numbers are compared as the text peghole printed (shortest round-trip formatting, so equal
# text is equal bits); only the timings, the thread count and the merged-file count differ
# (tests/cli_sweep_shard.rs compares the same way).
python3 - "$WORK/merged.json" "$WORK/full.json" "$SHARDS" <<'EOF' || fail "the merge differs from the unsharded sweep"
import json, sys

def load(path):
    try:
        with open(path) as f:
            return json.load(f, parse_float=str, parse_int=str)
    except (OSError, ValueError) as e:
        sys.exit(f"{path}: not peghole's JSON: {e}")

merged, full, shards = load(sys.argv[1]), load(sys.argv[2]), sys.argv[3]
if merged.get("merged_files") != shards:
    sys.exit(f"merge read {merged.get('merged_files')} files, not {shards}")
for v in (merged, full):
    for key in ("wall_time_s", "threads", "merged_files"):
        if key not in v:
            sys.exit(f"no {key} in the output")
        del v[key]
    for run in v["runs"]:
        del run["wall_time_s"]
if list(merged) != list(full):
    sys.exit(f"fields differ: merge {list(merged)}, unsharded {list(full)}")
bad = [k for k in full if merged[k] != full[k]]
for k in bad:
    print(f"{k}: merge {json.dumps(merged[k])[:300]}\n   unsharded {json.dumps(full[k])[:300]}", file=sys.stderr)
if bad:
    sys.exit(f"fields that differ: {bad}")
print(f"test-local: merge of {shards} shards == unsharded sweep ({len(full['runs'])} runs, every field but timings)")
EOF
say "passed"
