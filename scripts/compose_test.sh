#!/usr/bin/env bash
# `make compose-test`: docker-compose.yml for real, to the goal, with no image registry.
#
#  1. dockerd: used if running, else started here (and stopped at the end); where it cannot
#     start (or cannot run a container) the test is skipped: one line, exit 0.
#  2. the base image zennav-base:bookworm: a minimal Debian bookworm (python3 3.11, venv, pip)
#     debootstrapped from the mirror this machine's apt uses, then `docker import`ed. Cached:
#     kept while the image exists (`docker image rm zennav-base:bookworm` to redo it).
#  3. the wheelhouse build/wheelhouse: the project and every dependency as wheels, pinned to
#     the versions in .venv (pip inside a build cannot verify this machine's TLS proxy, and a
#     robot may have no internet). Cached: only the project's own wheel is rebuilt (offline)
#     while pyproject.toml and .venv's versions are unchanged.
#  4. the image zennav:latest (Dockerfile, BASE_IMAGE=zennav-base:bookworm).
#  5. each run named on the command line, in turn, on that one image (default: plain, or
#     secure with ZENNAV_SECURE=1):
#       plain   docker-compose.yml with configs/compose.yaml;
#       secure  the secure profile: fresh keys in build/keys (zennav keys), docker-compose.secure.yml
#               over docker-compose.yml, configs/compose-secure.yaml (TLS, mutual auth, the ACL);
#       +kill   (plain+kill, secure+kill) mid-run, each service of ZENNAV_KILL (default
#               world_sim,local_planner) in turn has its container's main process SIGKILLed from
#               the host, as a crash would; compose's `restart: on-failure` restarts it, the
#               supervisor waits until the service's own status says it is back (world_sim:
#               resumed from its checkpoint at the sim time it died), and the robot still
#               reaches the goal; the container's RestartCount must be 1.
#     `docker-compose up -d`: one container per service, host network, the explicit loopback
#     endpoints of the config; a one-off container from the same image joins the mesh as the
#     supervisor ("up", port 7447), waits for every service to be ready, sends the scenario's
#     goal (zennav/goal_client.py), follows its GoalStatus and world_sim's SimOutcome: exit 0
#     when the goal succeeded (or the sim says reached), 1 otherwise.
#  6. `docker-compose down`, always; the services' logs are kept in build/compose-test/<run>/.
#     After a run that reached the goal, the recorder's file (build/recordings/, the recorder
#     container's volume) is checked: finished, every key of the drive, nothing missed.
#
# Bounded: every step has its own timeout and the whole test gives up after COMPOSE_TEST_TIMEOUT
# seconds (default 600, and 300 more for each run after the first). Environment: PYTHON (the
# venv's python, for pip), COMPOSE (the compose command; default docker-compose, else
# `docker compose`), DEBIAN_MIRROR (overrides the mirror read from /etc/apt),
# COMPOSE_TEST_TIMEOUT, ZENNAV_SECURE=1 (no runs named: the secure run), ZENNAV_KILL.
set -euo pipefail

cd "$(dirname "$0")/.."
ROOT=$PWD
PYTHON=${PYTHON:-$ROOT/.venv/bin/python}
BASE_IMAGE=zennav-base:bookworm
IMAGE=zennav:latest
PROJECT=zennav
RUNS=("$@")
if ((${#RUNS[@]} == 0)); then
    RUNS=(plain)
    ((${ZENNAV_SECURE:-0})) && RUNS=(secure)
fi
for spec in "${RUNS[@]}"; do
    case $spec in
    plain | secure | plain+kill | secure+kill) ;;
    *)
        echo "compose-test: unknown run '$spec' (plain, secure, plain+kill or secure+kill)" >&2
        exit 2
        ;;
    esac
done
KILL=${ZENNAV_KILL:-world_sim,local_planner} # the services a +kill run SIGKILLs, in turn
KEYS=$ROOT/build/keys # the secure profile's, mounted at /keys in every container
PORTS=(7447 7448 7449 7450 7451 7452 7453 7454)
WHEELHOUSE=$ROOT/build/wheelhouse
BUILD_OUT=$ROOT/build/compose-test
OUT=$BUILD_OUT # build/compose-test/<run> during a run
TOTAL=${COMPOSE_TEST_TIMEOUT:-$((600 + 300 * (${#RUNS[@]} - 1)))}
READY_TIMEOUT=180 # [s] wall, for every container's service to report ready
RUN_TIMEOUT=240   # [s] wall, from the goal to the outcome
T0=$SECONDS
DOCKERD_PID=""
STACK_UP=0

say() { echo "compose-test: $*" >&2; }
die() {
    say "FAILED: $*"
    exit 1
}
skip() {
    echo "compose-test: skipped: $*"
    exit 0
}
left() { # seconds left of the whole budget (at least 1: a step then times out at once)
    local n=$((TOTAL - (SECONDS - T0)))
    ((n > 0)) || n=1
    echo "$n"
}
bounded() { # bounded SECONDS CMD...: CMD within min(SECONDS, what is left)
    local t=$1
    shift
    local l
    l=$(left)
    ((t < l)) || t=$l
    timeout --kill-after=10 "$t" "$@"
}

COMPOSE_CMD=() # set below: docker-compose (1.29) or docker compose (v2), with -p and -f
RUN_CMD=()     # COMPOSE_CMD with the files of the run under way
compose() { "${RUN_CMD[@]}" "$@"; }

cleanup() {
    local rc=$?
    set +e
    if ((STACK_UP)); then
        mkdir -p "$OUT"
        compose logs --no-color >"$OUT/services.log" 2>&1
        if ((rc != 0)); then
            say "the services' last log lines (all of them in ${OUT#"$ROOT"/}/services.log):"
            tail -n 40 "$OUT/services.log" >&2
        fi
        bounded 60 docker rm -f zennav-supervisor >/dev/null 2>&1
        timeout 90 "${COMPOSE_DOWN[@]}" >/dev/null 2>&1 || say "docker-compose down failed"
    fi
    if [[ -n $DOCKERD_PID ]]; then
        kill "$DOCKERD_PID" 2>/dev/null
        for _ in $(seq 1 50); do
            kill -0 "$DOCKERD_PID" 2>/dev/null || break
            sleep 0.2
        done
    fi
    exit "$rc"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

# -- 0. tools ---------------------------------------------------------------------------------
for tool in docker dockerd debootstrap timeout; do
    command -v "$tool" >/dev/null ||
        die "$tool not found (apt-get install docker.io docker-compose debootstrap)"
done
command -v docker-compose >/dev/null || docker compose version >/dev/null 2>&1 ||
    die "neither docker-compose nor docker compose found (apt-get install docker-compose)"
if [[ -n ${COMPOSE:-} ]]; then
    read -r -a COMPOSE_CMD <<<"$COMPOSE" # may be two words: "docker compose"
elif command -v docker-compose >/dev/null; then
    COMPOSE_CMD=(docker-compose)
else
    COMPOSE_CMD=(docker compose)
fi
COMPOSE_CMD+=(-p "$PROJECT" -f "$ROOT/docker-compose.yml")
[[ -x $PYTHON ]] || die "no $PYTHON (make install)"
((EUID == 0)) || die "needs root (dockerd, debootstrap)"

# -- 1. dockerd -------------------------------------------------------------------------------
if ! docker info >/dev/null 2>&1; then
    mkdir -p "$OUT"
    dockerd >"$OUT/dockerd.log" 2>&1 &
    DOCKERD_PID=$!
    for _ in $(seq 1 60); do
        docker info >/dev/null 2>&1 && break
        if ! kill -0 "$DOCKERD_PID" 2>/dev/null; then
            DOCKERD_PID=""
            why=$(grep -v '^\s*$' "$OUT/dockerd.log" | tail -n 1 | cut -c1-200)
            skip "dockerd cannot start here: ${why:-it exited}"
        fi
        sleep 0.5
    done
    docker info >/dev/null 2>&1 || skip "dockerd did not answer within 30 s"
    say "started dockerd (pid $DOCKERD_PID, log build/compose-test/dockerd.log; stopped at the end)"
fi

# -- 2. the base image ------------------------------------------------------------------------
apt_mirror() { # the Debian mirror apt uses here: the first source serving the suite bookworm
    local f
    for f in /etc/apt/sources.list /etc/apt/sources.list.d/*.list; do
        [[ -f $f ]] || continue
        awk '$1 == "deb" { i = 2; if ($2 ~ /^\[/) { while ($i !~ /\]$/) i++; i++ }
                           if ($(i + 1) == "bookworm") { print $i; exit } }' "$f"
    done
    for f in /etc/apt/sources.list.d/*.sources; do
        [[ -f $f ]] || continue
        # deb822: paragraphs of Types/URIs/Suites
        awk 'BEGIN { RS = ""; FS = "\n" }
             { t = u = s = ""
               for (k = 1; k <= NF; k++) {
                 if ($k ~ /^Types:/) t = $k; if ($k ~ /^URIs:/) u = $k; if ($k ~ /^Suites:/) s = $k }
               if (t ~ /[ \t]deb([ \t]|$)/ && (s " ") ~ /[ \t]bookworm[ \t]/) {
                 sub(/^URIs:[ \t]*/, "", u); split(u, a, /[ \t]+/); print a[1]; exit } }' "$f"
    done
}
if docker image inspect "$BASE_IMAGE" >/dev/null 2>&1; then
    say "base image $BASE_IMAGE: cached"
else
    mirror=${DEBIAN_MIRROR:-$(apt_mirror | head -n 1)}
    [[ -n $mirror ]] || die "no bookworm source in /etc/apt (set DEBIAN_MIRROR=<Debian mirror URL>)"
    say "base image $BASE_IMAGE: debootstrap bookworm from $mirror"
    rootfs=$(mktemp -d /var/tmp/zennav-rootfs.XXXXXX)
    trap 'rm -rf "$rootfs"; cleanup' EXIT
    mkdir -p "$OUT"
    bounded 400 debootstrap --variant=minbase \
        --include=python3,python3-venv,python3-pip,ca-certificates \
        bookworm "$rootfs" "$mirror" >"$OUT/debootstrap.log" 2>&1 ||
        die "debootstrap failed (build/compose-test/debootstrap.log): $(tail -n 1 "$OUT/debootstrap.log")"
    rm -rf "$rootfs"/var/cache/apt/archives/*.deb "$rootfs"/var/lib/apt/lists/* \
        "$rootfs"/usr/share/doc/* "$rootfs"/usr/share/man/* "$rootfs"/usr/share/locale/*
    tar -C "$rootfs" -c . | bounded 120 docker import -c 'CMD ["/bin/bash"]' - "$BASE_IMAGE" \
        >/dev/null || die "docker import failed"
    rm -rf "$rootfs"
    trap cleanup EXIT
fi
# Can this dockerd run a container at all (cgroups, overlay, host network)?
if ! probe=$(bounded 60 docker run --rm --network host "$BASE_IMAGE" python3 -c \
    'import sys, venv; print(sys.version.split()[0])' 2>&1); then
    skip "dockerd cannot run a container here: $(echo "$probe" | tail -n 1 | cut -c1-200)"
fi
say "base image python $probe"

# -- 3. the wheelhouse ------------------------------------------------------------------------
mkdir -p "$WHEELHOUSE" "$OUT"
constraints=$OUT/constraints.txt
"$PYTHON" -m pip freeze --exclude-editable >"$constraints"
stamp=$(cat pyproject.toml "$constraints" | sha256sum | cut -d' ' -f1)
export SOURCE_DATE_EPOCH=${SOURCE_DATE_EPOCH:-$(git log -1 --format=%ct 2>/dev/null || echo 315532800)}
rm -f "$WHEELHOUSE"/zennav-*.whl
if [[ $(cat "$WHEELHOUSE/.stamp" 2>/dev/null) == "$stamp" ]]; then
    say "wheelhouse: cached dependencies; the project's wheel again (offline)"
    bounded 300 "$PYTHON" -m pip wheel -q --no-index --find-links "$WHEELHOUSE" --no-deps \
        --wheel-dir "$WHEELHOUSE" . >"$OUT/wheel.log" 2>&1 ||
        die "pip wheel failed (build/compose-test/wheel.log)"
else
    say "wheelhouse: the project and its dependencies, as in .venv"
    rm -f "$WHEELHOUSE"/*.whl "$WHEELHOUSE/.stamp"
    # setuptools too: the project's build backend, so the wheel can later be rebuilt offline
    bounded 300 "$PYTHON" -m pip wheel -q -c "$constraints" --wheel-dir "$WHEELHOUSE" \
        ".[viz]" "setuptools>=68" >"$OUT/wheel.log" 2>&1 ||
        die "pip wheel failed (build/compose-test/wheel.log): $(tail -n 1 "$OUT/wheel.log")"
    echo "$stamp" >"$WHEELHOUSE/.stamp"
fi
say "wheelhouse: $(find "$WHEELHOUSE" -name '*.whl' | wc -l) wheels, $(du -sh "$WHEELHOUSE" | cut -f1)"

# -- 4. the image -----------------------------------------------------------------------------
say "image $IMAGE on $BASE_IMAGE (log: build/compose-test/build.log)"
old_image=$(docker image inspect -f '{{.Id}}' "$IMAGE" 2>/dev/null || true)
bounded 600 docker build --build-arg BASE_IMAGE="$BASE_IMAGE" -t "$IMAGE" . \
    >"$OUT/build.log" 2>&1 || die "docker build failed (build/compose-test/build.log):
$(tail -n 15 "$OUT/build.log")"
# the image this build replaced is left untagged (some GB each time): ours to remove
new_image=$(docker image inspect -f '{{.Id}}' "$IMAGE")
if [ -n "$old_image" ] && [ "$old_image" != "$new_image" ]; then
    docker image rm "$old_image" >/dev/null 2>&1 || say "the previous $IMAGE ($old_image) is in use: kept"
fi
size=$(docker image inspect -f '{{.Size}}' "$IMAGE")
say "image $IMAGE: $((size / 1000000)) MB"

# -- 5. the runs ------------------------------------------------------------------------------
KILLED=() # the killed services' containers, "name id"
kill_service() { # kill_service NAME: its container's main process, SIGKILLed from the host
    # as a crash would; never `docker kill`, which docker counts as a manual stop and so never
    # restarts
    local name=$1 id pid
    id=$(docker ps -q --filter "label=com.docker.compose.project=$PROJECT" \
        --filter "label=com.docker.compose.service=$name") && [[ -n $id ]] || {
        say "no container of $name to kill"
        return 1
    }
    pid=$(docker inspect -f '{{.State.Pid}}' "$id") && ((pid > 0)) || {
        say "no process in $name's container"
        return 1
    }
    kill -KILL "$pid" || return 1
    echo "$name $id $(date +%s.%N)" >>"$OUT/kills"
    say "SIGKILLed $name's process (pid $pid on the host)"
}
watch_supervisor() { # the supervisor's stderr, passed on; its "kill <name>" lines done
    set +e
    local line
    while IFS= read -r line; do
        printf '%s\n' "$line" >&2
        if [[ $line =~ ^compose-test:\ supervisor:\ kill\ ([a-z_]+)\  ]]; then
            kill_service "${BASH_REMATCH[1]}"
        fi
    done
}

run_stack() { # run_stack SPEC: one run (plain, secure, plain+kill, secure+kill)
    local spec=$1 secure=0 kill="" config_in_image keys_mount=() t_run=$SECONDS
    [[ $spec == secure* ]] && secure=1
    [[ $spec == *+kill ]] && kill=$KILL
    OUT=$BUILD_OUT/$spec
    rm -rf "$OUT"
    mkdir -p "$OUT"
    RUN_CMD=("${COMPOSE_CMD[@]}")
    CONFIG_IN_IMAGE=/opt/zennav/configs/compose.yaml
    if ((secure)); then
        RUN_CMD+=(-f "$ROOT/docker-compose.secure.yml")
        CONFIG_IN_IMAGE=/opt/zennav/configs/compose-secure.yaml
        keys_mount=(-v "$KEYS:/keys")
    fi
    COMPOSE_DOWN=("${RUN_CMD[@]}" down --remove-orphans -t 5)
    say "run $spec${kill:+ (killing $kill)}"
    # the ports must be free on the host's loopback (host network)
    "$PYTHON" - "${PORTS[@]}" <<'PY' || die "a stack port is taken on 127.0.0.1; stop what uses it"
import socket, sys
busy = []
for p in sys.argv[1:]:
    with socket.socket() as s:
        # as a listener binds: connections of a previous run in TIME_WAIT do not count
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", int(p)))
        except OSError:
            busy.append(p)
if busy:
    print(f"compose-test: ports in use: {' '.join(busy)}", file=sys.stderr)
    sys.exit(1)
PY
    STACK_UP=1
    export ZENNAV_IMAGE=$IMAGE
    RECORDINGS=$ROOT/build/recordings # the recorder container's /recordings
    rm -rf "$RECORDINGS"
    mkdir -p "$RECORDINGS"
    bounded 60 "${COMPOSE_DOWN[@]}" >/dev/null 2>&1 || true
    if ((secure)); then # fresh test keys for every run: never a committed or a stale one
        rm -rf "$KEYS"
        "$PYTHON" -m zennav keys --out "$KEYS" --config "$ROOT/configs/compose-secure.yaml" >&2 ||
            die "zennav keys failed"
    fi
    say "docker-compose up: $(compose config --services | tr '\n' ' ')"
    bounded 120 "${RUN_CMD[@]}" up -d --no-build >"$OUT/up.log" 2>&1 ||
        die "docker-compose up failed: $(tail -n 5 "$OUT/up.log")"

    budget=$(left)
    ((budget > 20)) || die "no time left for the run"
    # The supervisor: joins the mesh as "up" (7447), like `zennav up` without starting anything.
    : >"$OUT/kills"
    mkfifo "$OUT/supervisor.stderr"
    watch_supervisor <"$OUT/supervisor.stderr" &
    local watcher=$!
    set +e
    bounded $((READY_TIMEOUT + RUN_TIMEOUT + 30)) docker run --rm -i --network host \
        "${keys_mount[@]}" --name zennav-supervisor "$IMAGE" python - "$CONFIG_IN_IMAGE" \
        "$READY_TIMEOUT" "$RUN_TIMEOUT" "$kill" 2>"$OUT/supervisor.stderr" <<'PY'
"""Wait until every service is ready, send the goal, follow its GoalStatus and the sim.

argv: config, ready timeout [s], run timeout [s] and, optionally, the services to kill mid-run
(comma-separated): for each in turn, once the sim is KILL_AFTER into the run (or past the one
before), the line "kill <name>" asks the host to SIGKILL its container's process; the next
comes once the service's own status says it is back (a new process: its uptime is younger than
the kill). world_sim must resume where it died, not from the start."""
import math
import sys
import threading
import time
from dataclasses import dataclass, field

from common.bus import ZenohBus
from common.messages import SimOutcome
from common.stack import UP, load_stack, mesh
from common.topics import Topics
from zennav.goal_client import GOAL_HOLDER, GoalClient, Heard, Resent, listen
from zennav.up_cmd import stack_goal

config, ready_timeout, run_timeout = sys.argv[1], float(sys.argv[2]), float(sys.argv[3])
to_kill = [n for n in (sys.argv[4] if len(sys.argv) > 4 else "").split(",") if n]
KILL_AFTER = 10.0  # [s] sim time into the run, or after the last killed one was back
BACK_TIMEOUT = 90.0  # [s] wall, from asking for a kill to the service's status saying ready
loaded = load_stack(config)
cfg = loaded.config
goal = stack_goal(loaded)
assert goal is not None, "the compose config has no goal and no world_sim scenario"
services = tuple(cfg.stack_services)
topics = Topics(cfg.namespace)
heard = Heard()


def say(text: str) -> None:
    print(f"compose-test: supervisor: {text}", file=sys.stderr, flush=True)


if cfg.security.enabled:  # its own Zenoh config, with this container's paths
    from zennav.security import write_configs

    write_configs(loaded, [UP])
bus = ZenohBus.open(*mesh(cfg.endpoints, UP), config_file=loaded.zenoh_config_for(UP))
listen(bus, topics, heard)


@dataclass
class Restarts:
    """world_sim's outcomes across its restarts: a new process counts its seq from 1 again."""

    lock: threading.Lock = field(default_factory=threading.Lock)
    last: tuple[int, float] = (0, 0.0)  # (seq, stamp [s]) of the newest outcome
    # (the old process's last stamp [s], the new one's first) at each restart
    gaps: list[tuple[float, float]] = field(default_factory=list)


restarts = Restarts()


def on_outcome(msg: SimOutcome) -> None:
    with restarts.lock:
        if msg.header.seq < restarts.last[0]:
            restarts.gaps.append((restarts.last[1], msg.header.stamp))
        restarts.last = (msg.header.seq, msg.header.stamp)


bus.subscribe(topics.sim_outcome, SimOutcome, on_outcome)


def ready() -> set[str]:
    return heard.ready(services, {})


def waiting() -> str:
    missing = sorted(set(services) - ready())
    with heard.lock:
        status = dict(heard.status)
    return ", ".join(
        f"{n} ({status[n].detail or status[n].state})" if n in status else n for n in missing
    )


t0 = time.monotonic()
last = -math.inf
while ready() != set(services):
    now = time.monotonic()
    if now - t0 > ready_timeout:
        say(f"not ready after {ready_timeout:.0f} s: {waiting()}")
        sys.exit(1)
    if now - last >= 5:
        last = now
        say(f"waiting for {waiting() or 'nothing'}")
    time.sleep(0.1)
say(f"all {len(services)} services ready in {time.monotonic() - t0:.1f} s; goal {goal}")

client = GoalClient(bus, topics, heard, 3.0, lambda: 0.0)
say(f"goal {client.send(goal[0], goal[1])} sent")
t1 = time.monotonic()
last = -math.inf
next_kill = KILL_AFTER  # [s] sim time
killing: tuple[str, float, float] | None = None  # (service, wall [s] asked, sim t [s] then)
while True:
    now = time.monotonic()
    with heard.lock:
        o = heard.outcome
    if killing is None and to_kill and o is not None and o.state == "running":
        if o.header.stamp >= next_kill:
            killing = (to_kill.pop(0), now, o.header.stamp)
            with restarts.lock:
                seen = len(restarts.gaps)
            say(f"kill {killing[0]} at sim t={o.header.stamp:.2f} s")
    elif killing is not None:
        name, asked, t_kill = killing
        with heard.lock:
            st = heard.status.get(name)
            st_at = heard.status_at.get(name, -math.inf)
        with restarts.lock:
            gaps = restarts.gaps[seen:]
        new = st is not None and st_at > asked and st.uptime < now - asked
        if new and name in ready() and (gaps or name != "world_sim"):
            line = f"{name} is back: ready {now - asked:.1f} s after the kill"
            if name == "world_sim":  # its outcomes: where the old process stopped, the new began
                died, resumed = gaps[0]
                line += f"; the sim died at t={died:.2f} s and resumed at t={resumed:.2f} s"
                if resumed < died - 1.0:  # the checkpoint is saved every step
                    say(f"{line}: it started over")
                    sys.exit(1)
            say(line)
            next_kill = (o.header.stamp if o is not None else t_kill) + KILL_AFTER
            killing = None
        elif now - asked > BACK_TIMEOUT:
            why = "no outcome of a new world_sim" if new and name in ready() else "not ready"
            say(f"{name} not back within {BACK_TIMEOUT:.0f} s of the kill: {why}")
            sys.exit(1)
    if GOAL_HOLDER in ready():  # it restarted, or never confirmed our goal: again
        again = client.confirm()
        if isinstance(again, Resent):
            say(f"goal {client.goal_id} sent again ({GOAL_HOLDER} {again.why})")
    gs = client.status()
    state = gs.state if gs is not None else "sent"
    sim = o.state if o is not None else "?"
    if now - last >= 5:
        last = now
        t = o.header.stamp if o is not None else 0.0
        d = o.distance_to_goal if o is not None else math.nan
        say(f"t={t:6.1f} s  dist {d:5.2f} m  goal {state}  sim {sim}  "
            f"ready {len(ready())}/{len(services)}")
    if (state == "succeeded" or sim == "reached") and (killing or to_kill):
        say(f"the robot reached the goal before every kill: {killing or to_kill} left")
        sys.exit(1)
    if state == "succeeded" or sim == "reached":
        t = o.header.stamp if o is not None else math.nan
        say(f"the robot reached the goal (goal {state}, sim {sim}, sim t={t:.1f} s, "
            f"{now - t1:.1f} s wall after the goal)")
        bus.close()
        sys.exit(0)
    if state == "aborted":
        say(f"goal {client.goal_id} aborted: {gs.reason if gs is not None else ''}")
        sys.exit(1)
    if sim in ("collision", "timeout"):
        say(f"the run ended without the goal: {sim} {o.hit if o is not None else ''}")
        sys.exit(1)
    if now - t1 > run_timeout:
        say(f"no outcome within {run_timeout:.0f} s (goal {state}, sim {sim})")
        sys.exit(1)
    time.sleep(0.05)
PY
    rc=$?
    wait "$watcher" # done with the supervisor's last line
    rm -f "$OUT/supervisor.stderr"
    set -e
    case $rc in
    0) say "the robot reached the goal in containers" ;;
    124 | 137) die "the supervisor ran out of time" ;;
    *) die "the robot did not reach the goal (supervisor exit $rc)" ;;
    esac
    if ((secure)); then # every container ran under the profile: the Zenoh config it wrote
        # shellcheck disable=SC2046 # one word per service
        "$PYTHON" - "$KEYS/zenoh" $(compose config --services) <<'PY' || die "not every service was secure"
"""Each service's Zenoh config: TLS only, mutual, a password, the access list denying by default."""
import json
import sys
from pathlib import Path

for name in sys.argv[2:]:
    z = json.loads((Path(sys.argv[1]) / f"{name}.json5").read_text())
    link, acl = z["transport"]["link"], z["access_control"]
    assert link["protocols"] == ["tls"] and link["tls"]["enable_mtls"] is True, name
    assert link["tls"]["listen_certificate"] == f"/keys/{name}.crt", name
    assert z["transport"]["auth"]["usrpwd"]["user"] == name, name
    assert acl["enabled"] is True and acl["default_permission"] == "deny", name
print(f"compose-test: {len(sys.argv) - 2} services, each over mutual TLS with its own "
      "certificate, a password and the access list (deny by default)", file=sys.stderr)
PY
    fi
    if [[ -n $kill ]]; then # each killed container restarted by docker, once, and by nothing else
        local name id at n started back resumed
        while read -r name id at; do
            read -r n started < <(docker inspect -f '{{.RestartCount}} {{.State.StartedAt}}' "$id")
            ((n == 1)) || die "$name's container restarted $n times, not once"
            back=$(awk -v a="$at" -v b="$(date -d "$started" +%s.%N)" 'BEGIN { printf "%.1f", b - a }')
            say "$name's container: restarted by docker (restart: on-failure), running again $back s after the kill"
        done <"$OUT/kills"
        [[ $(wc -l <"$OUT/kills") -eq $(tr ',' '\n' <<<"$kill" | wc -l) ]] ||
            die "not every service of $kill was killed"
        if [[ ,$kill, == *,world_sim,* ]]; then
            resumed=$(compose logs --no-color world_sim 2>&1 |
                grep -o 'resumed from /tmp/world_sim.checkpoint.json at t=[0-9.]* s: running') ||
                die "world_sim's log says no resume from its checkpoint"
            say "world_sim's log: $resumed"
        fi
    fi

    # -- 6. the recording: down first (SIGTERM: the recorder finishes its file), then read it ----
    compose logs --no-color >"$OUT/services.log" 2>&1 || true
    bounded 90 "${COMPOSE_DOWN[@]}" >/dev/null 2>&1 || die "docker-compose down failed"
    STACK_UP=0
    "$PYTHON" - "$RECORDINGS" <<'PY' || die "the recording in build/recordings is not complete"

"""The recorder container's file: finished, every key of the drive, nothing missed."""
import json
import subprocess
import sys
from pathlib import Path

files = sorted(Path(sys.argv[1]).glob("*.mcap"))
if len(files) != 1:
    sys.exit(f"compose-test: expected one recording in {sys.argv[1]}, found {len(files)}")
r = subprocess.run([sys.executable, "-m", "zennav", "info", str(files[0]), "--json"],
                   capture_output=True, text=True, check=False)
if r.returncode != 0:
    sys.exit(f"compose-test: {r.stderr.strip()}")
channels = {c["topic"]: c for c in json.loads(r.stdout)["channels"]}
want = ["map", "pose", "scan", "cmd_vel", "path", "goal", "goal_status", "view/map", "view/pose"]
empty = [t for t in want if channels.get(t, {}).get("count", 0) == 0]
missed = {t: c["missing"] for t, c in channels.items() if c["missing"]}
if empty or missed:
    sys.exit(f"compose-test: recording {files[0]}: no messages on {empty}, missed {missed}")
total = sum(c["count"] for c in channels.values())
print(f"compose-test: recording {files[0].name}: {len(channels)} channels, {total} messages, "
      "none missed", file=sys.stderr)
PY
    say "run $spec PASSED: the robot reached the goal in containers, recorded whole ($((SECONDS - t_run)) s)"
}

for spec in "${RUNS[@]}"; do
    run_stack "$spec"
done
say "PASSED: ${RUNS[*]}: the robot reached the goal in containers each time ($((SECONDS - T0)) s in all)"
