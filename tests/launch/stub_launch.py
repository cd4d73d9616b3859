"""Evaluates launch/apc_pointmaze.launch.py without ROS 2's launch (not on PyPI): stand-ins for
the launch and launch_ros classes it uses record what it asks for, and the node's command line
is built the way launch_ros's Node() builds it (`executable arguments... --ros-args -r
__node:=NAME -r __ns:=NAMESPACE --params-file FILE`, the parameters dict written as a
`/**: ros__parameters:` file). Prints the two processes' command lines as JSON.

    python stub_launch.py LAUNCH_FILE SHARE_DIR PARAMS_DIR name:=value ...
"""

import importlib.util
import json
import os
import sys
import types

launch_args = dict(a.split(":=", 1) for a in sys.argv[4:])
share, params_dir = sys.argv[2], sys.argv[3]


class LaunchConfiguration:
    def __init__(self, name):
        self.name = name


declared = {}


def resolve(x):
    if isinstance(x, LaunchConfiguration):
        return launch_args.get(x.name, declared.get(x.name))
    return x


class Action:
    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


class DeclareLaunchArgument(Action):
    def __init__(self, name, default_value=None, **kwargs):
        super().__init__(name, default_value=default_value, **kwargs)
        declared[name] = default_value


class ExecuteProcess(Action):
    def cmd(self):
        return [resolve(c) for c in self.kwargs["cmd"]]


class Node(Action):
    def cmd(self):
        k = self.kwargs
        cmd = [k["executable"], *[resolve(a) for a in k.get("arguments", [])], "--ros-args"]
        if k.get("name"):
            cmd += ["-r", f"__node:={resolve(k['name'])}"]
        ns = resolve(k.get("namespace"))
        if ns:
            cmd += ["-r", f"__ns:={ns}"]
        for i, p in enumerate(k.get("parameters", [])):
            path = os.path.join(params_dir, f"params_{i}.yaml")
            with open(path, "w") as f:
                json.dump({"/**": {"ros__parameters": p}}, f)  # JSON is YAML
            cmd += ["--params-file", path]
        for src, dst in k.get("remappings", []):
            cmd += ["-r", f"{resolve(src)}:={resolve(dst)}"]
        return cmd


def module(name, **attrs):
    m = types.ModuleType(name)
    m.__dict__.update(attrs)
    sys.modules[name] = m


module("launch", LaunchDescription=lambda actions: actions)
module("launch.actions", DeclareLaunchArgument=DeclareLaunchArgument,
       ExecuteProcess=ExecuteProcess, RegisterEventHandler=Action, Shutdown=Action)
module("launch.event_handlers", OnProcessExit=Action)
module("launch.substitutions", LaunchConfiguration=LaunchConfiguration)
module("launch_ros")
module("launch_ros.actions", Node=Node)
module("ament_index_python")
module("ament_index_python.packages", get_package_share_directory=lambda pkg: share)

spec = importlib.util.spec_from_file_location("launch_file", sys.argv[1])
launch_file = importlib.util.module_from_spec(spec)
spec.loader.exec_module(launch_file)
actions = launch_file.generate_launch_description()
print(json.dumps({
    "bridge": next(a.cmd() for a in actions if isinstance(a, ExecuteProcess)),
    "node": next(a.cmd() for a in actions if isinstance(a, Node)),
}))
