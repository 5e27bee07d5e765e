"""Which of a stack's nodes already run on this ROS_DOMAIN_ID (``scripts/run_stack.sh``).

``python -m los_mpc_guidance.tools.domain_check [--wait S] NAME...`` joins the domain of the
environment (``ROS_DOMAIN_ID``, discovery as configured) with a node of its own, watches the
graph for up to ``--wait`` seconds (DDS discovery is not instantaneous) and prints the fully
qualified names among ``/NAME...`` it found, one a line. Exit code 0: none found; 1: some
found (a second stack on the domain would share their topics: two plants, two /clock
sources); 2: it could not look (rclpy failed).
"""

from __future__ import annotations

import argparse
import os
import sys
import time


def running_nodes(names: list[str], wait_s: float) -> list[str]:
    """The fully qualified names ``/<name>`` of ``names`` seen on the domain within ``wait_s``."""
    import rclpy
    from rclpy.context import Context

    wanted = {'/' + n.strip('/') for n in names}
    ctx = Context()
    rclpy.init(context=ctx)
    try:
        node = rclpy.create_node(f'run_stack_domain_check_{os.getpid()}', context=ctx,
                                 start_parameter_services=False, enable_rosout=False)
        try:
            found: set[str] = set()
            end = time.monotonic() + wait_s
            while True:
                for name, ns in node.get_node_names_and_namespaces():
                    fq = (ns.rstrip('/') + '/' + name) if ns != '/' else '/' + name
                    if fq in wanted:
                        found.add(fq)
                if found or time.monotonic() >= end:
                    return sorted(found)
                time.sleep(0.1)
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog='domain_check', description=__doc__.split('\n\n')[0])
    ap.add_argument('--wait', type=float, default=2.0, help='seconds to watch the graph')
    ap.add_argument('names', nargs='+')
    args = ap.parse_args(argv)
    try:
        found = running_nodes(args.names, args.wait)
    except Exception as err:  # noqa: BLE001 - any rclpy failure: say so, exit 2
        print(f'domain_check: cannot look at the ROS graph: {err}', file=sys.stderr)
        return 2
    for fq in found:
        print(fq)
    return 1 if found else 0


if __name__ == '__main__':
    raise SystemExit(main())
