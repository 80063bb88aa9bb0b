"""The aerial-refuelling study's five approaches: simulate each, run the stack over it, judge it.

Each approach is a scenario file; its bag is rendered by the simulator into a work folder,
replayed through one node graph (``run_graph_over_bag``, as the demo does: by default the
demo's graph, less the overlay) with the approach's parameter overrides, and judged against the bag's mocap with the demo's
``report.evaluate_run``. The results make one markdown table, one JSON document, one error
plot and the trajectories (TUM: each tracker's T_camera_target, the fused T_world_camera) per approach.
"""
import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from ar_tracking.demo import report
from ar_tracking.demo.run import graph_with_parameters, run_graph_over_bag
from ar_tracking.errors import ArTrackingError, read_yaml
from ar_tracking.evaluation.trajectory import write_tum
from ar_tracking.launch.graph import GraphError, load_graph
from ar_tracking.sim.bag_output import write_bag
from ar_tracking.sim.scenario import Scenario, ScenarioError

CONFIG_KEYS = ('graph', 'inputs', 'target_topics', 'fused_topic', 'targets', 'approaches')


class ScenariosConfigError(ArTrackingError):
    """The scenarios configuration cannot be run as written; the message names the file and key."""


@dataclass
class Approach:
    name: str
    title: str
    scenario_path: Path
    parameters: dict = field(default_factory=dict)   # {node name: {parameter: value}}
    duration_s: float | None = None                  # cut the scenario short

    def scenario(self) -> Scenario:
        """The approach's scenario, cut to ``duration_s`` when given."""
        scenario = Scenario.from_yaml(self.scenario_path)
        if self.duration_s is None:
            return scenario
        if not 0 < self.duration_s <= scenario.duration_s:
            raise ScenarioError(f'duration_s {self.duration_s} is not in (0, {scenario.duration_s}] (the duration '
                                f'of {self.scenario_path.name})')
        data = yaml.safe_load(scenario.text)
        data['duration_s'] = self.duration_s
        return Scenario.from_text(yaml.safe_dump(data, sort_keys=False), base_dir=self.scenario_path.parent,
                                  source=str(self.scenario_path))


@dataclass
class ScenariosConfig:
    path: Path
    graph: Path
    inputs: list
    target_topics: list
    fused_topic: str
    targets: dict            # tracker target name -> scenario body
    approaches: list         # [Approach] in the configured order
    without: list            # graph nodes left out


def load_config(path) -> ScenariosConfig:
    path = Path(path)
    document = read_yaml(path, ScenariosConfigError, 'scenarios file')
    if not isinstance(document, dict):
        raise ScenariosConfigError(f'{path}: expected a mapping with keys {", ".join(CONFIG_KEYS)}')
    for key in CONFIG_KEYS:
        if key not in document:
            raise ScenariosConfigError(f'{path}: missing key {key!r}')
    if not isinstance(document['targets'], dict) or not document['targets']:
        raise ScenariosConfigError(f'{path}: targets: expected a mapping tracker target name -> scenario body')
    if not isinstance(document['approaches'], dict) or not document['approaches']:
        raise ScenariosConfigError(f'{path}: approaches: expected a mapping name -> {{scenario, ...}}')
    approaches = [_approach(name, entry, path) for name, entry in document['approaches'].items()]
    without = document.get('without', [])
    if not isinstance(without, list) or not all(isinstance(n, str) for n in without):
        raise ScenariosConfigError(f'{path}: without: expected a list of node names')
    for approach in approaches:
        # Here, not when its turn comes: a scenario file or duration_s it cannot run would stop the run there,
        # with the approaches before it simulated and their output written.
        try:
            approach.scenario()
        except ScenarioError as exc:
            raise ScenariosConfigError(f'{path}: approach {approach.name}: {exc}') from None
    graph = load_graph(path.parent / document['graph'])
    # Here, not once the approaches before it have been simulated: a node the graph lacks, an override for a node
    # left out, a parameter the node does not declare.
    graph_with_parameters(graph, {}, without)
    for approach in approaches:
        try:
            graph_with_parameters(graph, approach.parameters, without)
        except GraphError as exc:
            raise ScenariosConfigError(f'{path}: approach {approach.name}: {exc}') from None
    return ScenariosConfig(path, graph.path, list(document['inputs']),
                           list(document['target_topics']), str(document['fused_topic']), dict(document['targets']),
                           approaches, without)


def _approach(name: str, entry, path: Path) -> Approach:
    where = f'{path}: approaches.{name}'
    if not isinstance(entry, dict) or 'scenario' not in entry:
        raise ScenariosConfigError(f'{where}: expected a mapping with at least "scenario"')
    unknown = set(entry) - {'title', 'scenario', 'parameters', 'duration_s'}
    if unknown:
        raise ScenariosConfigError(f'{where}: unknown key(s) {", ".join(sorted(unknown))}')
    parameters = entry.get('parameters', {})
    if not isinstance(parameters, dict) or not all(isinstance(v, dict) for v in parameters.values()):
        raise ScenariosConfigError(f'{where}.parameters: expected {{node name: {{parameter: value}}}}')
    duration = entry.get('duration_s')
    if duration is not None and (isinstance(duration, bool) or not isinstance(duration, (int, float))):
        raise ScenariosConfigError(f'{where}.duration_s: expected a number of seconds, got {duration!r}')
    return Approach(name, str(entry.get('title', name)), (path.parent / entry['scenario']).resolve(), parameters,
                    None if duration is None else float(duration))


@dataclass
class ApproachResult:
    approach: Approach
    evaluation: report.RunEvaluation
    frames: int
    wall_s: float

    def to_json(self) -> dict:
        return {'title': self.approach.title, 'scenario': str(self.approach.scenario_path), 'frames': self.frames,
                'trackers': {t.name: t.to_json() for t in self.evaluation.trackers},
                'fused': self.evaluation.fused, 'wall_s': self.wall_s}


def run_approach(config: ScenariosConfig, approach: Approach, work_dir: Path, out_dir: Path,
                 progress: bool = True) -> ApproachResult:
    """Simulate the approach into ``work_dir``, replay it, judge it; its plot and TUM files go to ``out_dir``."""
    started = time.perf_counter()
    scenario = approach.scenario()
    bag_path = Path(work_dir) / approach.name
    write_bag(scenario, bag_path, compressed=True, progress=progress)
    outputs = {topic: 'visualization_msgs/msg/MarkerArray' for topic in config.target_topics}
    outputs[config.fused_topic] = 'nav_msgs/msg/Odometry'
    result = run_graph_over_bag(config.graph, bag_path, outputs, topics=config.inputs,
                                parameters=approach.parameters, without=config.without, progress=progress)
    estimates = result.tracker_trajectories(config.target_topics)
    fused = result.odometry_trajectory(config.fused_topic, name='fused_camera')
    judged = report.evaluate_run(bag_path, scenario, estimates, fused, config.targets)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    for trajectory in [estimates[name] for name in config.targets if name in estimates] + [fused]:
        write_tum(trajectory, out_dir / f'{trajectory.name}.tum')
    report.plot_errors(judged.trackers, judged.fused_evaluation, judged.outages_s, out_dir / 'errors.png',
                       title=f'{approach.title}: errors against motion capture')
    return ApproachResult(approach, judged, len(scenario.frame_times_ns()), time.perf_counter() - started)


def _mm(value) -> str:
    return '-' if value is None else f'{value * 1000:.2f}'


def _fixed(value, digits: int) -> str:
    return '-' if value is None else f'{value:.{digits}f}'


def markdown_table(results: list) -> str:
    """One row per approach and tracker, and one for the fused camera pose of each approach."""
    lines = ['| approach | tracker | ATE [mm] | median error [% of distance] | median rotation error [deg] | '
             'tracked (of visible frames) |',
             '|---|---|---|---|---|---|']
    for r in results:
        for t in r.evaluation.trackers:
            lines.append(f'| {r.approach.title} | {t.name} | {_mm(t.ate_m)} | '
                         f'{_fixed(t.median_err_pct_of_distance, 2)} | {_fixed(t.median_rot_deg, 3)} | '
                         f'{t.tracked_fraction * 100:.1f} % ({t.frames_tracked}/{t.frames_visible}) |')
        fused = r.evaluation.fused
        if fused is None:
            lines.append(f'| {r.approach.title} | fused camera | - | - | - | no pose published |')
        else:
            lines.append(f'| {r.approach.title} | fused camera | {_mm(fused["ate_m"])} | - | '
                         f'{_fixed(fused["median_rot_deg"], 3)} | {fused["pairs"]} poses |')
    return '\n'.join(lines) + '\n'


def plot_summary(results: list, path) -> None:
    """Per approach and tracker: median error as % of distance (log) and the tracked share of visible frames."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    names = [t.name for t in results[0].evaluation.trackers]
    x = np.arange(len(results))
    width = 0.8 / len(names)
    fig, axes = plt.subplots(2, 1, figsize=(10, 6.5), sharex=True)
    for k, name in enumerate(names):
        rows = [next(t for t in r.evaluation.trackers if t.name == name) for r in results]
        pct = [np.nan if t.median_err_pct_of_distance is None else t.median_err_pct_of_distance for t in rows]
        offset = x + (k - (len(names) - 1) / 2) * width
        axes[0].bar(offset, pct, width, label=name)
        axes[1].bar(offset, [t.tracked_fraction * 100 for t in rows], width, label=name)
    axes[0].set_yscale('log')
    axes[0].set_ylim(0.01, 100)   # a common baseline: bars on a log axis start at its bottom
    axes[0].set_ylabel('median error [% of distance]')
    axes[0].set_title('approaches: tracker errors against motion capture (missing bar: never tracked)')
    axes[0].legend(fontsize=8)
    axes[1].set_ylabel('tracked [% of visible frames]')
    axes[1].set_ylim(0, 105)
    axes[1].set_xticks(x, [r.approach.title for r in results])
    for ax in axes:
        ax.grid(alpha=0.3, axis='y')
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def write_report(out_dir: Path, results: list) -> dict:
    """report.md (the table, the summary and every approach's plot), summary.png and report.json;
    returns the JSON document."""
    document = {'approaches': {r.approach.name: r.to_json() for r in results}}
    plot_summary(results, out_dir / 'summary.png')
    (out_dir / 'report.json').write_text(json.dumps(document, indent=2, allow_nan=False) + '\n')
    lines = ['# ar_tracking approach scenarios', '',
             'The aerial-refuelling study\'s approaches, simulated, through the trackers and the fusion; truth: '
             'each scene\'s motion capture. Tracker errors are T_camera_target per frame (no alignment); the '
             'fused row is T_world_camera. "Visible" frames: the target\'s origin projects into the image.', '',
             markdown_table(results), '![summary](summary.png)', '']
    for r in results:
        lines += [f'## {r.approach.title}', '',
                  f'`{r.approach.scenario_path.name}`, {r.frames} frames, {r.wall_s:.0f} s.', '',
                  f'![{r.approach.name} errors]({r.approach.name}/errors.png)', '']
    (out_dir / 'report.md').write_text('\n'.join(lines))
    return document
