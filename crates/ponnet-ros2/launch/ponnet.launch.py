"""Launches the ponnet-ros2 node with a parameters file (ROS 2 `launch`, any distribution).

    ros2 launch crates/ponnet-ros2/launch/ponnet.launch.py \
        params_file:=crates/ponnet-ros2/config/ponnet.yaml node_name:=ponnet

The node is a cargo binary, not an ament package's executable: `binary` points at it
(default: the workspace's target/release/ponnet-ros2). Parameters come from `params_file`,
with the same names as the node's flags.
"""

import os

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, ExecuteProcess
from launch.substitutions import LaunchConfiguration

HERE = os.path.dirname(os.path.abspath(__file__))
WORKSPACE = os.path.normpath(os.path.join(HERE, "..", "..", ".."))


def generate_launch_description():
    binary = LaunchConfiguration("binary")
    params_file = LaunchConfiguration("params_file")
    node_name = LaunchConfiguration("node_name")
    return LaunchDescription([
        DeclareLaunchArgument(
            "binary",
            default_value=os.path.join(WORKSPACE, "target", "release", "ponnet-ros2"),
            description="the ponnet-ros2 executable (cargo build --release -p ponnet-ros2)"),
        DeclareLaunchArgument(
            "params_file",
            default_value=os.path.join(HERE, "..", "config", "ponnet.yaml"),
            description="ROS 2 parameters file with a ponnet (or /**) section"),
        DeclareLaunchArgument(
            "node_name", default_value="ponnet",
            description="node name; also selects the parameters file's section"),
        ExecuteProcess(
            cmd=[binary, "--ros-args", "--params-file", params_file,
                 "-r", ["__node:=", node_name]],
            name=node_name,
            output="screen"),
    ])
