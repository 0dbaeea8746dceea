"""Run one more Ray node (a raylet, its agents and later its workers) on 127.0.0.1, joined to a running
head; block until SIGTERM. Started by :class:`ray_cluster.LoopbackCluster`, not by hand.

Usage: ``python ray_node.py GCS_ADDRESS NUM_CPUS TEMP_DIR``; prints ``READY`` once the node has
registered with the head.

Why not ``ray start --address``: with ``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0`` (what keeps Ray on
127.0.0.1) it refuses a second node, and with ``=1`` it rewrites ``--node-ip-address=127.0.0.1`` to
the machine's outward address. Past that refusal ``ray start --address --block`` does no more than
this script: build the node's ``RayParams`` and start ``ray._private.node.Node(head=False)`` (the same
call ``ray.cluster_utils.Cluster.add_node``, the multi-node-on-one-machine utility of Ray's own test
suite, makes, with the same settings: a free node-manager port and agent port, no second log monitor).
"""

from __future__ import annotations

import sys
import time

from ray_cluster import LOOPBACK, READY  # this script's folder is first on sys.path


def main(address: str, num_cpus: int, temp_dir: str) -> None:
    import ray._private.node
    import ray._private.parameter
    import ray._private.services
    from ray._private.authentication.authentication_token_setup import ensure_token_if_auth_enabled

    params = ray._private.parameter.RayParams(
        gcs_address=address, node_ip_address=LOOPBACK, node_name=LOOPBACK, num_cpus=num_cpus, temp_dir=temp_dir,
        node_manager_port=0, min_worker_port=0, max_worker_port=0, include_log_monitor=False,
    )  # fmt: skip
    params.dashboard_agent_listen_port = None  # a free port, not the head agent's default one
    ensure_token_if_auth_enabled(None, create_token_if_missing=False)  # the cluster's token (RAY_AUTH_TOKEN_PATH)
    # shutdown_at_exit: SIGTERM stops the node's processes; spawn_reaper: they die with this process too.
    node = ray._private.node.Node(params, head=False, shutdown_at_exit=True, spawn_reaper=True)
    ray._private.services.wait_for_node(address, node.plasma_store_socket_name, timeout=120)  # registered
    print(f"{READY} node_id={node.unique_id}", flush=True)
    while True:
        time.sleep(60)


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]), sys.argv[3])
