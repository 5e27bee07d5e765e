"""What a search writes: the tables, the Pareto figure, ``summary.json`` and the printed summary.

- ``trials.csv``: one row per trial (number, source, K_y, K_Delta, K_mu, H_p, the three
  objectives, the rudder effort, not-converged runs, violations, fallbacks, state, feasible,
  pareto, reason);
- ``pareto.csv``: the feasible trials on the Pareto front of the three objectives, by settle
  time (the paper's trial is in it only if nothing dominates it);
- ``runs.csv``: every run (trial, scenario, settle time, overshoot, IAE, the efforts,
  violations, fallbacks, error);
- ``pareto.png``: settle time against overshoot, colour = control effort; the paper's trial and
  the pick marked and labelled, the overshoot bound drawn;
- ``summary.json``: the objective, the paper's trial, the pick, the front, budget and time.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

from .search import TrialRecord, TuneResult

TRIAL_COLUMNS = ('number', 'source', 'k_y', 'k_delta', 'k_mu', 'horizon', 'settle_mean_s',
                 'overshoot_max_m', 'effort_mean_m', 'rudder_mean_n_m_s', 'not_converged',
                 'violations', 'fallbacks', 'errors', 'state', 'feasible', 'pareto', 'reason')
RUN_COLUMNS = ('number', 'scenario', 'settle_s', 'overshoot_m', 'iae_m_s', 'effort_mu_m',
               'effort_rudder_n_m_s', 'violations', 'fallbacks', 'converged', 'error')
#: columns that depend on the machine, not on the spec and seed
TIMING_COLUMNS = ('worker', 'wall_s')

OBJECTIVE_TEXT = (
    'minimise, over the scenario set: the mean settling time into |y| < 0.05 m (a run that does '
    'not settle counts with its duration), the largest overshoot, and the control effort (mean '
    'integral of |mu| dt, the distance Delta travels); feasible: every run settles and no '
    'violation of (11)-(12). The pick: the lowest mean settle time among the feasible trials '
    'with overshoot <= {bound} m.')


def trial_row(t: TrialRecord) -> dict[str, Any]:
    e = t.evaluation
    return {'number': t.number, 'source': t.source, **t.weights.as_dict(),
            'settle_mean_s': e.settle_mean_s, 'overshoot_max_m': e.overshoot_max_m,
            'effort_mean_m': e.effort_mean_m, 'rudder_mean_n_m_s': e.rudder_mean_n_m_s,
            'not_converged': e.not_converged, 'violations': e.violations,
            'fallbacks': e.fallbacks, 'errors': e.errors, 'state': t.state,
            'feasible': e.feasible, 'pareto': t.pareto, 'reason': e.reason()}


def _cell(v: Any) -> Any:
    if isinstance(v, float):
        return '' if math.isnan(v) else repr(v)
    if v is None:
        return ''
    return v


def _write_csv(path: Path, columns: tuple[str, ...], rows: list[dict[str, Any]]) -> Path:
    with path.open('w', newline='') as f:
        w = csv.writer(f)
        w.writerow(columns)
        for r in rows:
            w.writerow([_cell(r.get(c)) for c in columns])
    return path


def write_tables(result: TuneResult, out: Path) -> list[Path]:
    rows = [trial_row(t) for t in result.trials]
    front = sorted((trial_row(t) for t in result.pareto),
                   key=lambda r: (r['settle_mean_s'], r['overshoot_max_m'], r['number']))
    runs = [{'number': t.number, **r.row()} for t in result.trials for r in t.evaluation.runs]
    return [_write_csv(out / 'trials.csv', TRIAL_COLUMNS, rows),
            _write_csv(out / 'pareto.csv', TRIAL_COLUMNS, front),
            _write_csv(out / 'runs.csv', RUN_COLUMNS + TIMING_COLUMNS, runs)]


def _label(t: TrialRecord) -> str:
    w = t.weights
    return (f'K_y={w.k_y:.3g}, K_Delta={w.k_delta:.2g}, K_mu={w.k_mu:.2g}, H_p={w.horizon}')


def write_figure(result: TuneResult, out: Path) -> Path:
    """``pareto.png``: every completed trial, settle time against overshoot, coloured by effort."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    done = [t for t in result.trials if t.state == 'COMPLETE']
    feas = [t for t in done if t.evaluation.feasible]
    infeas = [t for t in done if not t.evaluation.feasible]
    fig, ax = plt.subplots(figsize=(9, 7.5))
    if infeas:
        ax.scatter([t.evaluation.settle_mean_s for t in infeas],
                   [t.evaluation.overshoot_max_m for t in infeas], marker='x', color='0.6',
                   s=25, label=f'infeasible ({len(infeas)}): a run did not settle (counted at '
                   f'{result.spec.duration:g} s) or violated (11)-(12)')
    if feas:
        effort = [t.evaluation.effort_mean_m for t in feas]
        sc = ax.scatter([t.evaluation.settle_mean_s for t in feas],
                        [t.evaluation.overshoot_max_m for t in feas], c=effort,
                        cmap='viridis', s=30, label=f'feasible ({len(feas)})', zorder=2)
        fig.colorbar(sc, ax=ax, label='control effort: mean integral of |mu| dt [m]')
        front = sorted(result.pareto, key=lambda t: t.evaluation.settle_mean_s)
        if front:
            ax.scatter([t.evaluation.settle_mean_s for t in front],
                       [t.evaluation.overshoot_max_m for t in front], s=90,
                       facecolors='none', edgecolors='k', linewidths=1.0, zorder=3,
                       label=f'Pareto front of the three objectives ({len(front)})')
    ax.axhline(result.spec.overshoot_max_m, color='tab:red', ls='--', lw=0.8,
               label=f'overshoot bound {result.spec.overshoot_max_m} m')
    pick = result.pick
    paper_name = 'paper = pick' if pick is not None and pick.number == result.paper.number \
        else 'paper'
    marks = [(result.paper, paper_name, 'tab:red', '*', (-10, -90))]
    if pick is not None and pick.number != result.paper.number:
        marks.append((pick, 'pick', 'tab:orange', 'D', (-10, -110)))
    for t, name, colour, marker, offset in marks:
        e = t.evaluation
        if t.state != 'COMPLETE':
            continue
        ax.scatter([e.settle_mean_s], [e.overshoot_max_m], marker=marker, s=220 if marker == '*'
                   else 90, color=colour, edgecolors='k', zorder=4,
                   label=f'{name} (trial {t.number}): {_label(t)}')
        ax.annotate(f'{name}: {e.settle_mean_s:.1f} s, {e.overshoot_max_m:.3f} m',
                    (e.settle_mean_s, e.overshoot_max_m), xytext=offset,
                    textcoords='offset points', fontsize=9, color=colour,
                    arrowprops={'arrowstyle': '-', 'color': colour, 'lw': 0.6})
    ax.set_xlabel(f'mean settling time into |y| < 0.05 m over {len(result.spec.scenarios)} '
                  'scenarios [s]')
    ax.set_ylabel('largest overshoot [m]')
    ax.set_title(f'los_mpc_tune: {len(result.trials)} trials '
                 f'({result.spec.study.sampler}, seed {result.spec.study.seed}) of '
                 'K_y, K_Delta, K_mu, H_p')
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7.5, loc='upper center', bbox_to_anchor=(0.5, -0.1), ncol=2)
    path = out / 'pareto.png'
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def summary_doc(result: TuneResult) -> dict[str, Any]:
    pick = result.pick
    return {
        'objective': OBJECTIVE_TEXT.format(bound=result.spec.overshoot_max_m),
        'objectives': ['settle_mean_s', 'overshoot_max_m', 'effort_mean_m'],
        'scenarios': [s.name for s in result.spec.scenarios],
        'duration_s': result.spec.duration,
        'sampler': result.spec.study.sampler, 'seed': result.spec.study.seed,
        'trials': len(result.trials),
        'feasible': sum(1 for t in result.trials if t.evaluation.feasible),
        'failed': sum(1 for t in result.trials if t.state == 'FAIL'),
        'paper': trial_row(result.paper),
        'pick': trial_row(pick) if pick is not None else None,
        'pareto': [t.number for t in sorted(result.pareto,
                                            key=lambda t: t.evaluation.settle_mean_s)],
        'paper_on_front': result.paper.pareto,
        'workers': result.workers, 'wall_s': result.wall_s,
    }


def write_report(result: TuneResult, out: Path) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    paths = write_tables(result, out)
    paths.append(write_figure(result, out))
    path = out / 'summary.json'
    path.write_text(json.dumps(summary_doc(result), indent=2, default=str) + '\n')
    paths.append(path)
    return paths


def format_summary(result: TuneResult, limit: int = 8) -> str:
    """The best trade-offs against the paper's weights, as text."""
    def row(t: TrialRecord, name: str) -> list[str]:
        e, w = t.evaluation, t.weights
        return [name, str(t.number), f'{w.k_y:.3g}', f'{w.k_delta:.2g}', f'{w.k_mu:.2g}',
                str(w.horizon), f'{e.settle_mean_s:.2f}', f'{e.overshoot_max_m:.4f}',
                f'{e.effort_mean_m:.2f}', 'yes' if e.feasible else 'no']

    head = ['', 'trial', 'K_y', 'K_Delta', 'K_mu', 'H_p', 'settle mean [s]', 'overshoot max [m]',
            'effort [m]', 'feasible']
    rows = [head, row(result.paper, 'paper')]
    pick = result.pick
    if pick is not None:
        rows.append(row(pick, 'pick'))
    front = sorted(result.pareto, key=lambda t: t.evaluation.settle_mean_s)
    for t in front[:limit]:
        rows.append(row(t, 'front'))
    widths = [max(len(r[i]) for r in rows) for i in range(len(head))]
    lines = ['  '.join(c.ljust(wd) for c, wd in zip(r, widths)) for r in rows]
    n_feas = sum(1 for t in result.trials if t.evaluation.feasible)
    lines.insert(0, f'{len(result.trials)} trials ({n_feas} feasible, '
                 f'{sum(1 for t in result.trials if t.state == "FAIL")} failed) in '
                 f'{result.wall_s:.1f} s on {result.workers} workers; Pareto front: '
                 f'{len(front)} trials{" (the paper is on it)" if result.paper.pareto else ""}'
                 + (f', {len(front) - limit} more in pareto.csv' if len(front) > limit else ''))
    p = result.paper.evaluation
    if pick is None:
        lines.append(f'no feasible trial with overshoot <= {result.spec.overshoot_max_m} m')
    elif pick.number == result.paper.number:
        lines.append('pick: the paper\'s weights (no feasible trial settles faster within the '
                     f'overshoot bound {result.spec.overshoot_max_m} m)')
    else:
        e = pick.evaluation
        lines.append(f'pick (overshoot <= {result.spec.overshoot_max_m} m): mean settle '
                     f'{e.settle_mean_s:.2f} s against the paper\'s {p.settle_mean_s:.2f} s '
                     f'({e.settle_mean_s - p.settle_mean_s:+.2f} s), overshoot '
                     f'{e.overshoot_max_m:.4f} m against {p.overshoot_max_m:.4f} m, effort '
                     f'{e.effort_mean_m:.2f} m against {p.effort_mean_m:.2f} m')
    return '\n'.join(lines)
