"""The GaitNet graph for machines with a real ROS 2 Jazzy install (launch/launch_ros).

    ros2 launch gaitnet_tools gaitnet.launch.py mode:=lockstep policy:=single_leg \
        void_density:=0.2 duration:=20.0 foxglove:=true foxglove_port:=8765

The same three processes as `ros2 run gaitnet_tools bringup` (which is what machines
without launch use), with the packages' params files plus these overrides.
"""

from ament_index_python.packages import get_package_share_directory
from gaitnet_planner.registry import DEFAULT_POLICY, POLICY_NAMES
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, RegisterEventHandler
from launch.conditions import IfCondition
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node


def params(package: str, name: str) -> str:
    return f'{get_package_share_directory(package)}/config/{name}'


def generate_launch_description() -> LaunchDescription:
    mode = LaunchConfiguration('mode')
    lockstep = PythonExpression(["'", mode, "' == 'lockstep'"])
    sim = Node(package='gaitnet_sim', executable='sim', name='sim', output='screen',
               parameters=[params('gaitnet_sim', 'sim.yaml'), {
                   'mode': mode,
                   'terrain.kind': LaunchConfiguration('terrain'),
                   'terrain.void_density': LaunchConfiguration('void_density'),
                   'terrain.seed': LaunchConfiguration('seed'),
                   'max_duration': LaunchConfiguration('duration')}])
    controller = Node(package='gaitnet_control', executable='controller', name='controller',
                      output='screen',
                      parameters=[params('gaitnet_control', 'controller.yaml'),
                                  {'mode': mode, 'wait_for_planner': lockstep}])
    planner = Node(package='gaitnet_planner', executable='planner', name='planner',
                   output='screen',
                   parameters=[params('gaitnet_planner', 'planner.yaml'),
                               {'mode': mode, 'policy': LaunchConfiguration('policy'),
                                'seed': LaunchConfiguration('seed')}])
    # optional: the graph live in Foxglove (ws://127.0.0.1:<foxglove_port>)
    bridge = Node(package='gaitnet_tools', executable='foxglove_bridge', output='screen',
                  arguments=['--port', LaunchConfiguration('foxglove_port')],
                  condition=IfCondition(LaunchConfiguration('foxglove')))
    return LaunchDescription([
        DeclareLaunchArgument('mode', default_value='lockstep'),
        DeclareLaunchArgument('terrain', default_value='strip'),
        DeclareLaunchArgument('void_density', default_value='0.2'),
        DeclareLaunchArgument('seed', default_value='0'),
        DeclareLaunchArgument('duration', default_value='20.0'),
        DeclareLaunchArgument('policy', default_value=DEFAULT_POLICY, choices=POLICY_NAMES),
        DeclareLaunchArgument('foxglove', default_value='false'),
        DeclareLaunchArgument('foxglove_port', default_value='8765'),
        bridge, planner, controller, sim,
        # Any required node's exit ends the graph: the sim's (max_duration reached or a
        # crash), the controller's or the planner's (a crash: no node runs on without them).
        *(RegisterEventHandler(OnProcessExit(
            target_action=node,
            on_exit=[EmitEvent(event=Shutdown(reason=f'{name} exited'))]))
          for name, node in (('sim', sim), ('controller', controller), ('planner', planner))),
    ])
