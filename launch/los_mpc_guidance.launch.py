"""ros2 launch los_mpc_guidance los_mpc_guidance.launch.py [name:=value ...]

The four nodes of the stack - vessel_plant, autopilot, mpc_planner and (with ``record:=true``)
mcap_recorder - with the installed ``config/guidance.yaml``, as ``scripts/run_stack.sh`` starts
them: the plant is the simulated clock (``use_sim_time`` on every node), every node trusts only
the stack's own publishers, and the plant stops after ``duration`` seconds of simulated time,
which ends the launch.

Arguments (``ros2 launch los_mpc_guidance los_mpc_guidance.launch.py --show-args``):

- ``namespace``: ROS namespace of all four nodes and their relative topics (default: none);
- ``lockstep``: ``true`` (default): simulated time advances only when every node has answered;
  ``false``: free-running at real time (``real_time_factor`` 1);
- ``record``: ``true`` (default) starts mcap_recorder, ``false`` does not;
- ``route``: a route file (``config/routes/*.yaml`` format), or the name of a shipped one
  (``survey``, ``zigzag``); default none (the straight path of ``guidance.yaml``);
- ``output_dir``: the bag folder the recorder creates (it must not exist); default
  ``runs/bags/los_mpc_<UTC time>`` under the current directory;
- ``duration``: simulated seconds, 0 = until Ctrl-C; default 100 (the paper's experiment), or with
  a route its length at the nominal ``u_d`` + 60 s (the rule of ``los_mpc_paper --route``);
- ``params_file``: the parameter file (default: the installed ``config/guidance.yaml``);
- ``vessel``: a vessel file's name (``cybership2``, ``otter``) or path: every node gets
  ``vessel.file`` and the plant starts at its ``u_d``, as ``run_stack.sh --vessel`` (default:
  the params file's vessel).
"""

from __future__ import annotations

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchContext, LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.events.process import ProcessExited
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

PACKAGE = 'los_mpc_guidance'

#: (name, default, description) of every launch argument
ARGUMENTS = (
    ('namespace', '', 'ROS namespace of the four nodes (default: none)'),
    ('lockstep', 'true', 'true: simulated time advances only when every node has answered; '
     'false: free-running at real time'),
    ('record', 'true', 'true: start mcap_recorder (a bag of the run); false: no recorder'),
    ('route', '', 'a route file (config/routes format) or the name of a shipped route '
     '(survey, zigzag); empty: the straight path of the params file'),
    ('output_dir', '', 'bag folder for the recorder to create (must not exist); empty: '
     'runs/bags/los_mpc_<UTC time>'),
    ('duration', '', 'simulated seconds, 0 = until stopped; empty: 100, or with a route its '
     'length at u_d + 60 s'),
    ('params_file', '', 'parameter file; empty: share/los_mpc_guidance/config/guidance.yaml'),
    ('vessel', '', 'a vessel file name (cybership2, otter) or path (docs/vessels.md); empty: '
     "the params file's vessel"),
)


def _flag(name: str, text: str) -> bool:
    t = text.strip().lower()
    if t in ('true', '1', 'yes', 'on'):
        return True
    if t in ('false', '0', 'no', 'off'):
        return False
    raise ValueError(f"launch argument {name}:={text!r}: must be true or false")


def _route_file(share: str, text: str) -> str:
    """The route file of the ``route`` argument: a path, or a shipped route's name."""
    if not text:
        return ''
    if os.path.isfile(text):
        return os.path.abspath(text)
    shipped = os.path.join(share, 'config', 'routes', f'{text}.yaml')
    if os.path.isfile(shipped):
        return shipped
    names = sorted(f[:-5] for f in os.listdir(os.path.join(share, 'config', 'routes'))
                   if f.endswith('.yaml'))
    raise ValueError(f'launch argument route:={text!r}: no such file, nor a shipped route '
                     f'(shipped: {", ".join(names)})')


def _vessel(text: str) -> tuple[str, float | None]:
    """``(vessel file path, its u_d)`` of the ``vessel`` argument (``('', None)``: none)."""
    if not text:
        return '', None
    from los_mpc_guidance.core.vessels import load_vessel
    from los_mpc_guidance.errors import ParameterError
    try:
        spec = load_vessel(text)
    except ParameterError as err:
        raise ValueError(f'launch argument vessel:={text!r}: {err}') from err
    return str(spec.path.resolve()), spec.u_d


def _duration(text: str, route_file: str, u_d: float | None = None) -> float:
    """Simulated seconds of the run (see the module docstring)."""
    if text:
        try:
            d = float(text)
        except ValueError:
            raise ValueError(f'launch argument duration:={text!r}: not a number of seconds')
        if not d >= 0.0 or d == float('inf'):
            raise ValueError(f'launch argument duration:={text!r}: must be finite and >= 0')
        return d
    if not route_file:
        return 100.0
    from los_mpc_guidance.core.guidance import GuidanceParams
    from los_mpc_guidance.core.route import load_route
    speed = GuidanceParams().u_d if u_d is None else u_d
    return float(round(sum(load_route(route_file).lengths) / speed + 60.0))


def _nodes(context: LaunchContext) -> list:
    arg = {name: LaunchConfiguration(name).perform(context) for name, _, _ in ARGUMENTS}
    share = get_package_share_directory(PACKAGE)
    params_file = arg['params_file'] or os.path.join(share, 'config', 'guidance.yaml')
    lockstep = _flag('lockstep', arg['lockstep'])
    record = _flag('record', arg['record'])
    route_file = _route_file(share, arg['route'])
    vessel_file, vessel_u_d = _vessel(arg['vessel'])
    duration = _duration(arg['duration'], route_file, vessel_u_d)
    namespace = arg['namespace']

    # what run_stack.sh puts in its overlay, given after the params file and the route file
    shared = {
        'use_sim_time': True,
        'trusted.planner': 'mpc_planner',
        'trusted.autopilot': 'autopilot',
        'trusted.plant': 'vessel_plant',
    }
    if lockstep:
        shared['lockstep.enabled'] = True
    if vessel_file:
        shared['vessel.file'] = vessel_file
    plant_only = {} if vessel_u_d is None else {'initial.u': vessel_u_d}
    files = [params_file] + ([route_file] if route_file else [])
    waits = (['mcap_recorder'] if record else []) + ['autopilot', 'mpc_planner']
    plant = Node(
        package=PACKAGE, executable='vessel_plant', name='vessel_plant', namespace=namespace,
        output='screen',
        parameters=[*files, {**shared, 'publish_clock': True, 'real_time_factor': 1.0,
                             'wait_for_ready': ','.join(waits), 'duration': duration,
                             **plant_only}])
    actions: list = []
    if record:
        rec: dict = dict(shared)
        if arg['output_dir']:
            rec['output_dir'] = os.path.abspath(arg['output_dir'])
        actions.append(Node(package=PACKAGE, executable='mcap_recorder', name='mcap_recorder',
                            namespace=namespace, output='screen', parameters=[*files, rec]))
    actions += [
        plant,
        Node(package=PACKAGE, executable='autopilot', name='autopilot', namespace=namespace,
             output='screen', parameters=[*files, shared]),
        Node(package=PACKAGE, executable='mpc_planner', name='mpc_planner', namespace=namespace,
             output='screen', parameters=[*files, shared]),
    ]
    # the plant exits 0 after `duration` of simulated time: the run is over; any other exit
    # before the shutdown fails the launch (ros2 launch exits 1)
    actions += [RegisterEventHandler(OnProcessExit(target_action=node, on_exit=_exited))
                for node in list(actions)]
    return actions


def _exited(event: ProcessExited, context: LaunchContext) -> list:
    """The end of the run (the plant's exit 0), or an error for any other exit before it."""
    if context.is_shutdown:
        return []  # stopped by the launch itself (the run's end or Ctrl-C)
    name = event.action.name
    if event.returncode == 0 and name.startswith('vessel_plant'):
        return [EmitEvent(event=Shutdown(reason='vessel_plant simulated the whole duration'))]
    raise RuntimeError(f'{name} exited with code {event.returncode} before the run ended '
                       '(see its output above)')


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=default, description=desc)
         for name, default, desc in ARGUMENTS]
        + [OpaqueFunction(function=_nodes)])
