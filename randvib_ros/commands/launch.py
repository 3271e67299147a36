"""
`randvib ros launch FILE.yaml`: start a set of randvib nodes as subprocesses.

The file uses the subset of the `ros2 launch` YAML format that a set of randvib nodes needs,
so the same file also runs under `ros2 launch` where ROS is fully installed::

    launch:
      - node:
          pkg: randvib_ros
          exec: randvib_node
          name: randvib              # optional, default randvib
          namespace: truss             # optional
          output: screen             # optional, accepted and ignored (always screen)
          ros_args: '--log-level warn'   # optional, extra ROS arguments
          param:
            - {name: psd, value: gevs-qual}
            - {name: model, value: $(find-pkg-share randvib_ros)/examples/bracket_fe}
            - {from: $(find-pkg-share randvib_ros)/config/randvib.yaml}

``$(find-pkg-share PKG)`` is replaced in `from` paths, string values and `ros_args`.
Parameters apply in the order given (a later entry overrides an earlier one). Each node's
output is printed with a ``[namespace/name]`` prefix. SIGINT or SIGTERM (Ctrl-C) stops every
node with SIGINT and waits for it (SIGTERM, then SIGKILL, after `STOP_TIMEOUT_S`); the exit
status is then 128 + the signal's number, as a shell reports it (130 for Ctrl-C, 143 for
SIGTERM). Without a signal it is the first non-zero status of a node, or 0 once all exited.
No rclpy needed here: each node runs in its own process.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import os
from pathlib import Path
import re
import shlex
import signal
import subprocess
import sys
import tempfile
import threading

import yaml

from randvib_ros.core.errors import InputError
from randvib_ros.recording.interfaces import ensure_ament_prefix

PACKAGE = 'randvib_ros'
EXECUTABLES = {'randvib_node': 'randvib_ros.node.server'}
"""Executables a launch file may start, and the module each one runs."""

NODE_KEYS = frozenset(('pkg', 'exec', 'name', 'namespace', 'param', 'output', 'ros_args'))
STOP_TIMEOUT_S = 10.0
"""Seconds a node gets to exit after SIGINT, then again after SIGTERM [s]."""

SIGNAL_EXIT_BASE = 128
"""Exit status after a stopping signal: this plus its number (130 = SIGINT, shell style)."""

_FIND_PKG_SHARE = re.compile(r'\$\(find-pkg-share\s+([A-Za-z0-9_]+)\)')


@dataclass
class NodeSpec:
    """
    One node of a launch file.

    Attributes
    ----------
    name, namespace : str
        Node name and namespace ('' = the root namespace).
    params : list of dict or str
        In order: inline values (a dict) or a params file path (str).
    ros_args : list of str
        Extra arguments after ``--ros-args``.

    """

    name: str
    namespace: str
    params: list = field(default_factory=list)
    ros_args: list = field(default_factory=list)

    @property
    def label(self) -> str:
        """'namespace/name' (or 'name'), the prefix of its output lines."""
        return f'{self.namespace.strip("/")}/{self.name}'.lstrip('/')

    @property
    def full_name(self) -> str:
        """The node's fully qualified name, e.g. '/truss_a/randvib'."""
        return f'/{self.label}'


def substitute(text: str) -> str:
    """Replace ``$(find-pkg-share PKG)`` by the package's share folder."""
    def share(match):
        from ament_index_python import PackageNotFoundError, get_package_share_directory

        ensure_ament_prefix()
        try:
            return get_package_share_directory(match.group(1))
        except PackageNotFoundError:
            raise InputError(f'find-pkg-share must name an installed package, got '
                             f'{match.group(1)!r}') from None

    return _FIND_PKG_SHARE.sub(share, text)


def parse_launch(data) -> list[NodeSpec]:
    """The nodes of a parsed launch YAML document; `InputError` for anything unsupported."""
    if not isinstance(data, dict) or not isinstance(data.get('launch'), list):
        raise InputError("launch file must hold a list under 'launch', got "
                         f'{type(data).__name__}')
    nodes = []
    for number, entry in enumerate(data['launch'], start=1):
        if not isinstance(entry, dict) or list(entry) != ['node']:
            keys = list(entry) if isinstance(entry, dict) else entry
            raise InputError(f"launch entry {number} must be a 'node' (the only action "
                             f'supported), got {keys!r}')
        nodes.append(_parse_node(entry['node'], number))
    if not nodes:
        raise InputError('launch file must start at least one node, got none')
    labels = [n.full_name for n in nodes]
    duplicates = sorted({n for n in labels if labels.count(n) > 1})
    if duplicates:
        raise InputError(f'launch nodes must have distinct names, got {duplicates[0]!r} twice')
    return nodes


def _parse_node(node, number: int) -> NodeSpec:
    where = f'launch entry {number}'
    if not isinstance(node, dict):
        raise InputError(f'{where} must map node keys to values, got {node!r}')
    unknown = sorted(set(node) - NODE_KEYS)
    if unknown:
        raise InputError(f'{where} keys must be among {", ".join(sorted(NODE_KEYS))}, '
                         f'got {unknown[0]!r}')
    if node.get('pkg') != PACKAGE or node.get('exec') not in EXECUTABLES:
        raise InputError(f'{where} must run pkg {PACKAGE} exec '
                         f'{"|".join(EXECUTABLES)}, got {node.get("pkg")!r} '
                         f'{node.get("exec")!r}')
    params = []
    for item in node.get('param') or []:
        if isinstance(item, dict) and set(item) == {'from'}:
            params.append(substitute(str(item['from'])))
        elif isinstance(item, dict) and set(item) == {'name', 'value'}:
            # As written: the node itself takes an integer for a double (`converted_value`).
            name, value = str(item['name']), item['value']
            if isinstance(value, str):
                value = substitute(value)
            if params and isinstance(params[-1], dict):
                params[-1][name] = value
            else:
                params.append({name: value})
        else:
            raise InputError(f'{where} param entries must be {{name: N, value: V}} or '
                             f'{{from: FILE}}, got {item!r}')
    namespace = str(node.get('namespace') or '').strip('/')
    return NodeSpec(name=str(node.get('name') or 'randvib'),
                    namespace=f'/{namespace}' if namespace else '',
                    params=params, ros_args=shlex.split(substitute(str(node.get('ros_args')
                                                                         or ''))))


def load_launch(path: str) -> list[NodeSpec]:
    """Read and parse a launch YAML file."""
    try:
        with open(path) as handle:
            data = yaml.safe_load(handle)
    except OSError as exc:
        raise InputError(f'launch file must be readable, got {path!r} ({exc.strerror})'
                         ) from None
    except yaml.YAMLError as exc:
        raise InputError(f'launch file must be YAML, got {path!r} '
                         f'({str(exc).splitlines()[0]})') from None
    return parse_launch(data)


def node_command(spec: NodeSpec, folder: str) -> list[str]:
    """The command line of one node; inline parameters go to params files in `folder`."""
    command = [sys.executable, '-m', EXECUTABLES['randvib_node'], '--ros-args',
               '-r', f'__node:={spec.name}']
    if spec.namespace:
        command += ['-r', f'__ns:={spec.namespace}']
    for index, params in enumerate(spec.params):
        if isinstance(params, dict):
            path = Path(folder) / f'{spec.label.replace("/", "__")}_{index}.yaml'
            path.write_text(yaml.safe_dump({spec.full_name: {'ros__parameters': params}}))
            params = str(path)
        elif not os.path.isfile(params):
            raise InputError(f'param from must be a readable file, got {params!r}')
        command += ['--params-file', params]
    return command + spec.ros_args


class Launcher:
    """Runs the nodes of a launch file and stops them on request."""

    def __init__(self, nodes: list[NodeSpec], stream=None):
        self.nodes = nodes
        self.stream = stream if stream is not None else sys.stdout
        self.processes: list[subprocess.Popen] = []
        self._readers: list[threading.Thread] = []
        self._stop = threading.Event()
        self.signal: int | None = None          # the signal that asked for the stop, if any
        self._write_lock = threading.Lock()
        self._folder = tempfile.TemporaryDirectory(prefix='randvib-launch-')

    def start(self) -> None:
        """Start every node, each in its own session (signals come from the launcher)."""
        env = {**os.environ, 'PYTHONUNBUFFERED': '1'}
        commands = [node_command(spec, self._folder.name) for spec in self.nodes]
        for spec, command in zip(self.nodes, commands):
            process = subprocess.Popen(
                command, stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env, text=True,
                start_new_session=True)
            self.processes.append(process)
            self._say(spec.label, f'started, pid {process.pid}')
            reader = threading.Thread(target=self._relay, args=(spec.label, process),
                                      daemon=True)
            reader.start()
            self._readers.append(reader)

    def request_stop(self, signum: int | None = None, _frame=None) -> None:
        """Ask `wait` to stop the nodes (a signal handler: `signum` is kept for the status)."""
        if signum is not None and self.signal is None:
            self.signal = signum
        self._stop.set()

    def wait(self) -> int:
        """Until a stop request or every node's exit; then stop the rest. The exit status."""
        while not self._stop.wait(0.1):
            if all(p.poll() is not None for p in self.processes):
                break
        self.stop()
        codes = [p.returncode for p in self.processes]
        for spec, code in zip(self.nodes, codes):
            self._say(spec.label, f'exited with code {code}')
        if self.signal is not None:
            return SIGNAL_EXIT_BASE + self.signal
        return next((c for c in codes if c != 0), 0)

    def stop(self) -> None:
        """SIGINT every running node and wait; escalate to SIGTERM, then SIGKILL."""
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            alive = [p for p in self.processes if p.poll() is None]
            if not alive:
                break
            for process in alive:
                process.send_signal(sig)
            for process in alive:
                try:
                    process.wait(timeout=STOP_TIMEOUT_S)
                except subprocess.TimeoutExpired:
                    pass
        for reader in self._readers:
            reader.join(timeout=1.0)
        self._folder.cleanup()

    def _relay(self, label: str, process: subprocess.Popen) -> None:
        for line in process.stdout:
            self._say(label, line.rstrip('\n'))

    def _say(self, label: str, text: str) -> None:
        with self._write_lock:
            print(f'[{label}] {text}', file=self.stream, flush=True)


def run_launch(args) -> int:
    """`randvib ros launch FILE`: run until Ctrl-C (or every node has exited)."""
    launcher = Launcher(load_launch(args.file))
    previous = {sig: signal.signal(sig, launcher.request_stop)
                for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        launcher.start()
        return launcher.wait()
    finally:
        launcher.stop()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
