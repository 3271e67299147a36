"""
`randvib bag info|verify|export` (no ROS graph) and the shared helpers of `record|replay`.

`info` prints a log's files, size, time span, topics with types and counts, the service
events' request and response counts and the metadata record. `verify` recomputes every
logged evaluate request (and every sweep result) with the current code and model and
reports the largest relative difference per field. `export` writes the sweep results as
CSV or JSON for a spreadsheet. None of these imports rclpy; `record` and `replay` live in
`randvib_ros.node.bag_ros`.
"""

from __future__ import annotations

import csv
import dataclasses
from dataclasses import dataclass, field
import datetime
import io
import json
import math
import sys
import warnings

import numpy as np

from randvib_ros.core.errors import InputError, RandvibError
from randvib_ros.recording.layout import (
    REQUEST_RECEIVED,
    RESPONSE_SENT,
    SERVICE_EVENT_SUFFIX,
)
from randvib_ros.recording.reader import LogReader, open_log

EXIT_DIFFERS = 1
"""`verify`: some field differs by more than the tolerance."""

DEFAULT_TOLERANCE = 1e-9
"""`verify`: largest relative difference accepted [-]."""

SWEEP_FIELDS = ('component_mass', 'sigma_g', 'miles_sigma_g', 'envelope_sigma_g',
                'envelope_fc_hz', 'modes_used')
"""SweepResult fields that `verify` recomputes."""


def _time_text(stamp_ns: int | None) -> str:
    if stamp_ns is None:
        return '-'
    moment = datetime.datetime.fromtimestamp(stamp_ns / 1e9, tz=datetime.UTC)
    return f'{moment:%Y-%m-%d %H:%M:%S.%f} UTC ({stamp_ns / 1e9:.9f})'


def _size_text(size: int) -> str:
    for unit in ('B', 'KiB', 'MiB', 'GiB'):
        if size < 1024 or unit == 'GiB':
            return f'{size:.1f} {unit}' if unit != 'B' else f'{size} B'
        size /= 1024
    return f'{size} B'


def is_service_event(topic: str, type_name: str) -> bool:
    """rosbag2's rule: a topic '<service>/_service_event' of a type 'pkg/srv/Name_Event'."""
    return topic.endswith(SERVICE_EVENT_SUFFIX) and '/srv/' in type_name \
        and type_name.endswith('_Event')


# --- info --------------------------------------------------------------------------------------

def log_info(reader: LogReader) -> dict:
    """Everything `info` prints, as plain data."""
    files = reader.summary()
    topics: dict[str, dict] = {}
    for summary in files:
        for topic in summary.topics.values():
            entry = topics.setdefault(topic.name, {'name': topic.name, 'type': topic.type_name,
                                                   'count': 0})
            entry['count'] += topic.message_count
    services = {}
    event_topics = [t for t in topics.values() if is_service_event(t['name'], t['type'])]
    if event_topics:
        counts = {t['name']: [0, 0] for t in event_topics}
        for message, decoded in reader.decoded([t['name'] for t in event_topics]):
            kind = decoded.info.event_type
            counts[message.topic][0 if kind in (0, REQUEST_RECEIVED) else 1] += 1
        for t in event_topics:
            name = t['name'][:-len(SERVICE_EVENT_SUFFIX)]
            services[name] = {'name': name, 'type': t['type'][:-len('_Event')],
                              'events': t['count'], 'requests': counts[t['name']][0],
                              'responses': counts[t['name']][1]}
    starts = [f.start_ns for f in files if f.start_ns is not None]
    ends = [f.end_ns for f in files if f.end_ns is not None]
    return {
        'files': [{'path': str(f.path), 'size': f.size, 'complete': f.complete,
                   'messages': f.message_count, 'chunks': f.chunk_count,
                   'recovered_bytes': f.recovered_bytes} for f in files],
        'size': sum(f.size for f in files),
        'messages': sum(f.message_count for f in files),
        'start_ns': min(starts) if starts else None,
        'end_ns': max(ends) if ends else None,
        'duration_s': (max(ends) - min(starts)) / 1e9 if starts else 0.0,
        'topics': [t for t in topics.values() if t['name'] not in
                   {s['name'] + SERVICE_EVENT_SUFFIX for s in services.values()}],
        'services': list(services.values()),
        'metadata': reader.run_metadata(),
    }


def run_info(args) -> int:
    """`randvib bag info LOG`: files, size, time span, topics, services, metadata."""
    data = log_info(open_log(args.log))
    if args.json:
        print(json.dumps(data))
        return 0
    lines = []
    for k, f in enumerate(data['files']):
        state = 'closed cleanly' if f['complete'] else (
            f'NOT CLOSED: no summary, {f["messages"]} messages recovered from '
            f'{f["chunks"]} complete chunks ({_size_text(f["recovered_bytes"])} read)')
        lines.append(f'{"Files:" if k == 0 else "":<19}{f["path"]} ({state})')
    lines += [
        f'{"Bag size:":<19}{_size_text(data["size"])}',
        f'{"Storage id:":<19}mcap',
        f'{"Duration:":<19}{data["duration_s"]:.3f} s',
        f'{"Start:":<19}{_time_text(data["start_ns"])}',
        f'{"End:":<19}{_time_text(data["end_ns"])}',
        f'{"Messages:":<19}{data["messages"]}',
    ]
    lines.append(f'{"Topic information:":<19}' + ('' if data['topics'] else 'none'))
    for t in data['topics']:
        lines.append(f'  Topic: {t["name"]} | Type: {t["type"]} | Count: {t["count"]} | '
                     'Serialization Format: cdr')
    lines.append(f'{"Service information:":<19}' + ('' if data['services'] else ' none'))
    for s in data['services']:
        lines.append(f'  Service: {s["name"]} | Type: {s["type"]} | Request Count: '
                     f'{s["requests"]} | Response Count: {s["responses"]} | '
                     'Serialization Format: cdr')
    for m in data['metadata']:
        lines.append(f'{"Recorded by:":<19}{m.get("package", "?")} '
                     f'{m.get("package_version", "?")}, node {m.get("node", "?")}, since '
                     f'{_time_text(m["since_ns"])}')
        lines.append(f'  model {m.get("model_source", "?")} (modal data sha256 '
                     f'{m.get("model_hash", "?")[:16]}...)')
        lines.append('  parameters: ' + ', '.join(f'{k}={v}' for k, v in
                                                  sorted(m['parameters'].items())))
    print('\n'.join(line.rstrip() for line in lines))
    return 0


# --- verify ------------------------------------------------------------------------------------

@dataclass
class FieldDrift:
    """The largest relative difference of one field over the recomputed messages."""

    field: str
    largest: float = 0.0
    where: str = ''
    compared: int = 0


@dataclass
class VerifyReport:
    """What `verify` found: drift per field of the evaluate responses and the sweeps."""

    requests: int = 0
    sweeps: int = 0
    unpaired: int = 0
    notes: list[str] = field(default_factory=list)
    evaluate: dict[str, FieldDrift] = field(default_factory=dict)
    sweep: dict[str, FieldDrift] = field(default_factory=dict)

    def largest(self) -> float:
        """The largest relative difference of any field [-]."""
        drifts = list(self.evaluate.values()) + list(self.sweep.values())
        return max((d.largest for d in drifts), default=0.0)


def relative_difference(logged, recomputed) -> float:
    """
    Largest |a - b| / max(|a|, |b|) over the elements of two values [-].

    0 for equal values (zeros included); inf when lengths or non-numeric values differ.
    """
    if isinstance(logged, str) or isinstance(recomputed, str) or isinstance(logged, bool):
        return 0.0 if logged == recomputed else math.inf
    a = np.atleast_1d(np.asarray(logged, dtype=float))
    b = np.atleast_1d(np.asarray(recomputed, dtype=float))
    if a.shape != b.shape:
        return math.inf
    if a.size == 0:
        return 0.0
    scale = np.maximum(np.abs(a), np.abs(b))
    diff = np.abs(a - b)
    with np.errstate(invalid='ignore', divide='ignore'):
        ratio = np.where(diff == 0, 0.0, diff / np.where(scale == 0, 1.0, scale))
    ratio = np.where(np.isnan(ratio), math.inf, ratio)
    return float(ratio.max())


def _comparable(value):
    if isinstance(value, (list, tuple)) and value and isinstance(value[0], str):
        return list(value)
    if isinstance(value, (str, bool, int, float)):
        return value
    return np.asarray(value, dtype=float)


def _is_text(value) -> bool:
    return isinstance(value, str) or (isinstance(value, (list, tuple))
                                       and any(isinstance(v, str) for v in value))


def _note(drifts: dict[str, FieldDrift], name: str, logged, recomputed, where: str) -> None:
    drift = drifts.setdefault(name, FieldDrift(name))
    if _is_text(logged) or _is_text(recomputed):
        # Text (a message, warnings) either matches or has drifted.
        same = (list(logged) == list(recomputed) if not isinstance(logged, str)
                else logged == recomputed)
        value = 0.0 if same else math.inf
    else:
        value = relative_difference(_comparable(logged), _comparable(recomputed))
    drift.compared += 1
    if not drift.where or value > drift.largest:
        drift.largest, drift.where = value, where


class _Settings:
    """The node's parameters in force at each time of the log, as `NodeSettings`."""

    def __init__(self, reader: LogReader, report: VerifyReport):
        from randvib_ros.messages.convert import model_hash
        from randvib_ros.messages.settings import PARAMETER_DEFAULTS, settings_from_parameters

        self._build = settings_from_parameters
        self._hash = model_hash
        self._records = reader.run_metadata()
        self._cache: dict[str, object] = {}
        self._report = report
        self._checked: set[str] = set()
        if not self._records:
            report.notes.append("no randvib metadata record: the node's default parameters "
                                f'are assumed ({json.dumps(PARAMETER_DEFAULTS)})')

    def at(self, stamp_ns: int):
        record = None
        for candidate in self._records:
            if candidate['since_ns'] <= stamp_ns or record is None:
                record = candidate
        values = {} if record is None else {
            k: v for k, v in record['parameters'].items() if not k.startswith('log_')}
        key = json.dumps(values, sort_keys=True)
        if key not in self._cache:
            self._cache[key] = self._build(values)
        settings = self._cache[key]
        if record is not None and record.get('model_hash') and key not in self._checked:
            self._checked.add(key)
            now = self._hash(settings.model)
            if now != record['model_hash']:
                self._report.notes.append(
                    f'model {settings.model.source}: modal data changed since the log '
                    f'(sha256 {record["model_hash"][:16]}... then, {now[:16]}... now)')
        return settings


def verify_log(reader: LogReader, sweeps: bool = True, progress=None) -> VerifyReport:
    """
    Recompute every logged evaluate request (and sweep result) with the current code.

    `progress(done, total)`, if given, is called as each message (service event or sweep
    result) has been dealt with.
    """
    from randvib_ros.core.errors import RandvibWarning

    report = VerifyReport()
    settings_at = _Settings(reader, report)
    response_fields: dict[str, list[str]] = {}
    pending: dict[tuple, tuple] = {}
    topics = [t for f in reader.summary() for t in f.topics.values()]
    services = {t.name: t.type_name.rsplit('/', 1)[-1][:-len('_Event')] for t in topics
                if is_service_event(t.name, t.type_name)
                and t.type_name.endswith(tuple(f'/{name}_Event' for name in RECOMPUTED))}
    event_topics = set(services)
    sweep_topics = {t.name for t in topics if t.type_name == 'randvib_interfaces/msg/SweepResult'}
    total = sum(t.message_count for t in topics if t.name in event_topics | sweep_topics)
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', RandvibWarning)
        messages = reader.decoded(sorted(event_topics | sweep_topics))
        for message, decoded in _reported(messages, total, progress):
            if message.topic in sweep_topics:
                if sweeps:
                    _verify_sweep(report, settings_at.at(message.log_time_ns), decoded,
                                  message.log_time_ns)
                continue
            info = decoded.info
            key = (message.topic, tuple(info.client_gid), info.sequence_number)
            if info.event_type in (REQUEST_RECEIVED, 0) and decoded.request:
                pending[key] = (decoded.request[0], message.log_time_ns)
                continue
            if info.event_type not in (RESPONSE_SENT, 3) or not decoded.response:
                continue
            if key not in pending:
                report.unpaired += 1
                continue
            request, stamp = pending.pop(key)
            service = services[message.topic]
            recomputed = RECOMPUTED[service](request, settings_at.at(stamp))
            logged = decoded.response[0]
            if service not in response_fields:
                response_fields[service], missing = compared_fields(recomputed, logged)
                if missing:
                    report.notes.append(f'{service} response fields not in the log (recorded '
                                        f'before they existed), not compared: '
                                        f'{", ".join(missing)}')
            report.requests += 1
            where = f'{service} request {info.sequence_number} at {stamp / 1e9:.6f} s'
            for name in response_fields[service]:
                for field_name, old, new in _field_values(name, getattr(logged, name),
                                                          getattr(recomputed, name)):
                    _note(report.evaluate, field_name, old, new, where)
    report.unpaired += len(pending)
    return report


def _recompute_component(request, settings):
    """An `EvaluateComponent` response recomputed with the current code."""
    from randvib_ros.core.analysis import evaluate_component
    from randvib_ros.messages.convert import (
        request_to_specs,
        response_from_error,
        response_from_load,
    )

    try:
        return response_from_load(evaluate_component(
            settings.model, settings.psd, *request_to_specs(request, settings),
            placements=settings.placements))
    except RandvibError as exc:
        return response_from_error(str(exc))


def _recompute_assembly(request, settings):
    """An `EvaluateAssembly` response recomputed with the current code."""
    from randvib_interfaces.srv import EvaluateAssembly

    from randvib_ros.core.analysis import evaluate_assembly
    from randvib_ros.messages.convert import (
        assembly_request_to_specs,
        response_from_assembly,
        response_from_error,
    )

    try:
        return response_from_assembly(evaluate_assembly(
            settings.model, settings.psd, assembly_request_to_specs(request, settings),
            placements=settings.placements))
    except RandvibError as exc:
        return response_from_error(str(exc), EvaluateAssembly)


RECOMPUTED = {'EvaluateComponent': _recompute_component, 'EvaluateAssembly': _recompute_assembly}
"""The logged services `verify` recomputes: their response from a request and the settings."""


def _field_values(name: str, logged, recomputed):
    """
    (field, logged, recomputed) to compare for one response field.

    A list of messages (an assembly's `components`) gives each of their fields, the
    components' values one after the other, as 'components.sigma_g'.
    """
    messages = [value for value in (logged, recomputed) if isinstance(value, list) and value
                and hasattr(value[0], 'get_fields_and_field_types')]
    if not messages:
        return [(name, logged, recomputed)]

    def joined(values, field_name):
        return np.concatenate([np.atleast_1d(np.asarray(getattr(m, field_name), float))
                               for m in values]) if values else np.zeros(0)

    return [(f'{name}.{field_name}', joined(logged, field_name),
             joined(recomputed, field_name))
            for field_name in messages[0][0].get_fields_and_field_types()]


def _reported(items, total: int, progress):
    """The `items`, calling `progress(done, total)` once each has been dealt with."""
    for done, item in enumerate(items, start=1):
        yield item
        if progress is not None:
            progress(done, total)


def compared_fields(recomputed, logged) -> tuple[list[str], list[str]]:
    """
    The response fields to compare, and those the logged message lacks.

    A log written before a field was added to the interface decodes with its own schema,
    without that field: it is reported, not compared.
    """
    names = list(recomputed.get_fields_and_field_types())
    return ([n for n in names if hasattr(logged, n)], [n for n in names if not hasattr(logged, n)])


def _verify_sweep(report: VerifyReport, settings, logged, stamp_ns: int) -> None:
    from randvib_interfaces.action import Sweep

    from randvib_ros.messages.convert import (
        COMPANION_ARRAYS,
        goal_to_sweep,
        sweep_result_from_grid,
    )

    goal = Sweep.Goal(
        node_id=logged.node_id, direction=logged.direction,
        excitation_direction=logged.excitation_direction,
        fc_hz=[float(v) for v in logged.fc_hz], mu=[float(v) for v in logged.mu],
        damping_ratio=float(logged.damping_ratio),
        modes=','.join(str(int(m)) for m in logged.modes_used), method=logged.method,
        # A log recorded before sweeps had companions has none.
        **{field: list(getattr(logged, field, [])) for field in COMPANION_ARRAYS})
    call = goal_to_sweep(goal, settings)
    call = dataclasses.replace(call, max_points=max(call.max_points,
                                                    len(logged.fc_hz) * len(logged.mu)))
    report.sweeps += 1
    where = f'sweep {report.sweeps} at {stamp_ns / 1e9:.6f} s'
    try:
        grid = call.run(settings.model, settings.psd)
    except RandvibError as exc:
        report.notes.append(f'{where}: cannot be recomputed now: {exc}')
        for name in SWEEP_FIELDS:
            _note(report.sweep, name, 0.0, [0.0, 0.0], where)
        return
    recomputed = sweep_result_from_grid(grid, goal, call, settings.model.source)
    for name in SWEEP_FIELDS:
        _note(report.sweep, name, getattr(logged, name), getattr(recomputed, name), where)


def run_verify(args) -> int:
    """`randvib bag verify LOG`: exit 1 when a field differs by more than --tolerance."""
    if not args.tolerance >= 0:
        raise InputError(f'tolerance must be >= 0, got {args.tolerance}')
    from randvib_ros.commands.progress import ProgressBar

    with ProgressBar('verify', quiet=args.quiet) as bar:
        report = verify_log(open_log(args.log), sweeps=not args.no_sweeps, progress=bar)
    largest = report.largest()
    ok = largest <= args.tolerance
    if args.json:
        print(json.dumps({
            'ok': ok, 'tolerance': args.tolerance, 'largest': largest,
            'requests': report.requests, 'sweeps': report.sweeps,
            'unpaired_events': report.unpaired, 'notes': report.notes,
            'evaluate': {k: vars(v) for k, v in report.evaluate.items()},
            'sweep': {k: vars(v) for k, v in report.sweep.items()}}))
        return 0 if ok else EXIT_DIFFERS
    for note in report.notes:
        print(f'note: {note}')
    for title, drifts in (('evaluate responses', report.evaluate),
                          ('sweep results', report.sweep)):
        if not drifts:
            continue
        print(f'{title}: field, largest relative difference, where')
        for drift in drifts.values():
            flag = '' if drift.largest <= args.tolerance else '   EXCEEDS TOLERANCE'
            print(f'  {drift.field:<24} {drift.largest:10.3g}   {drift.where}{flag}')
    if report.unpaired:
        print(f'note: {report.unpaired} service events without their pair (not compared)')
    verdict = 'PASS' if ok else 'FAIL'
    print(f'verify: {report.requests} evaluate requests, {report.sweeps} sweeps recomputed; '
          f'largest relative difference {largest:.3g} (tolerance {args.tolerance:g}): '
          f'{verdict}')
    return 0 if ok else EXIT_DIFFERS


# --- export ------------------------------------------------------------------------------------

CSV_COLUMNS = ('sweep', 'log_time_ns', 'stamp_s', 'model_source', 'node_id', 'direction',
               'excitation_direction', 'damping_ratio', 'method', 'mu', 'component_mass_kg',
               'fc_hz', 'sigma_g', 'miles_sigma_g', 'envelope_sigma_g', 'envelope_fc_hz')
"""Columns of `export --format csv`: one row per (sweep, mu, f_c)."""


def sweep_records(reader: LogReader) -> list[dict]:
    """Each logged sweep result as the `randvib sweep --json` object plus its context."""
    from randvib_ros.io.report import sweep_to_dict
    from randvib_ros.messages.convert import grid_from_sweep_result

    topics = sorted({t.name for f in reader.summary() for t in f.topics.values()
                     if t.type_name == 'randvib_interfaces/msg/SweepResult'})
    out = []
    for index, (message, result) in enumerate(reader.decoded(topics), start=1):
        out.append({
            'sweep': index, 'topic': message.topic, 'log_time_ns': message.log_time_ns,
            'stamp_s': result.stamp.sec + result.stamp.nanosec * 1e-9,
            'model_source': result.model_source, 'node_id': result.node_id,
            'direction': result.direction,
            'excitation_direction': result.excitation_direction,
            'damping_ratio': result.damping_ratio,
            **sweep_to_dict(grid_from_sweep_result(result)),
        })
    return out


def sweeps_csv(records: list[dict]) -> str:
    """CSV text of sweep records: one row per (sweep, mu, f_c), SI units in the names."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator='\n')
    writer.writerow(CSV_COLUMNS)
    for r in records:
        for i, mu in enumerate(r['mu']):
            for j, fc in enumerate(r['fc_hz']):
                writer.writerow([
                    r['sweep'], r['log_time_ns'], repr(r['stamp_s']), r['model_source'],
                    r['node_id'], r['direction'], r['excitation_direction'],
                    repr(r['damping_ratio']), r['method'], repr(mu),
                    repr(r['component_mass_kg'][i]), repr(fc), repr(r['sigma_g'][i][j]),
                    repr(r['miles_sigma_g'][i][j]), repr(r['envelope_sigma_g'][i]),
                    repr(r['envelope_fc_hz'][i])])
    return buffer.getvalue()


def run_export(args) -> int:
    """`randvib bag export LOG`: the sweep results as CSV or JSON (stdout or --output)."""
    fmt = args.format or ('json' if (args.output or '').endswith('.json') else 'csv')
    records = sweep_records(open_log(args.log))
    text = sweeps_csv(records) if fmt == 'csv' else json.dumps(records, indent=1) + '\n'
    if args.output:
        with open(args.output, 'w') as handle:
            handle.write(text)
        print(f'{len(records)} sweep results -> {args.output}', file=sys.stderr)
    else:
        sys.stdout.write(text)
    return 0
