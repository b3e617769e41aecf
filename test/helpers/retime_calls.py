"""A client process of the load tests: calls ~/retime once per path, one call at a time.

Usage: python retime_calls.py NODE_NAME PATHS_JSON [TIMEOUT]
PATHS_JSON: {"joint_names": [...], "paths": [[[q...], ...], ...]} (each path a list of
waypoints). It retimes the first path once (discovery, within 30 s; not counted), prints
"ready", waits for a line on stdin (so that several clients start together), then makes the
calls. Each answer (within TIMEOUT s, default 30) must succeed and end at its own path's last
waypoint (an answer meant for another client would not); after 3 calls lost in a row it
stops. Prints one JSON line: calls, answered, succeeded, mismatched, errors (the first few, as
text) and seconds. Exits 0 whatever the outcome (the test judges). Ends on its parent's death
(PR_SET_PDEATHSIG), so it cannot outlive the test run.
"""
import ctypes
import json
import signal
import sys
import time

PR_SET_PDEATHSIG = 1


def main():
    ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
    from totp_ros.client import RetimerClient
    from totp_ros.messages import path_message

    node_name, paths_file = sys.argv[1], sys.argv[2]
    with open(paths_file) as stream:
        job = json.load(stream)
    names, paths = job["joint_names"], job["paths"]
    tally = {"calls": len(paths), "answered": 0, "succeeded": 0, "mismatched": 0, "errors": []}
    with RetimerClient(node_name, timeout=30.0) as client:
        client.retime(path_message(names, paths[0]))  # discovery may take a while
        client.timeout = float(sys.argv[3]) if len(sys.argv) > 3 else 30.0
        print("ready", flush=True)
        sys.stdin.readline()
        start = time.monotonic()
        lost = 0  # calls lost in a row
        for k, waypoints in enumerate(paths):
            try:
                response = client.retime(path_message(names, waypoints))
            except Exception as error:  # a lost call: counted, not fatal here
                tally["errors"].append(f"call {k} at {time.monotonic() - start:.2f} s: "
                                       f"{type(error).__name__}: {error}")
                lost += 1
                if lost == 3:  # the node is gone for this client: say so now, not at the end
                    break
                continue
            lost = 0
            tally["answered"] += 1
            if not response.success:
                tally["errors"].append(response.message)
                continue
            tally["succeeded"] += 1
            last = response.trajectory.points[-1].positions
            if max(abs(a - b) for a, b in zip(last, waypoints[-1])) > 1e-9:
                tally["mismatched"] += 1
        tally["seconds"] = time.monotonic() - start
    tally["errors"] = tally["errors"][:5]
    print(json.dumps(tally), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
