"""A campaign's summary: figures per grid point, and the plots.

Written next to ``results.csv`` (over the rows of the scenarios asked for):

- ``summary.json``: per group (a grid point, e.g. ``delta_mode=mpc``): scenarios, ok, errors,
  converged (into the 0.05-m band, staying there to the end) and its fraction, the settle-time
  distribution (quantiles, s), the worst case (the latest to settle, and the run that ends
  farthest from the path), constraint violations of Theorem 1 at the MPC samples and at every
  step (totals and runs with any), MPC solve times and statuses; where convergence fails (the
  converged fraction per quantile bin of each random factor); the error messages;
- ``summary.md``: the same as tables;
- ``yp_plane.png``: trajectories of the kept traces in the (y, psi - chi_p) plane, one panel per
  group (small multiples; the first :data:`MAX_PANELS` groups of a larger grid, said in the title);
- ``settle_times.png``: settle-time histograms and empirical CDFs; up to :data:`MAX_LEGEND`
  groups overlaid with a legend, more: one pooled histogram and a CDF per group coloured along
  a colour bar;
- ``convergence.png``: only when both ``y0`` and ``psi0`` are factors: each scenario at its
  (y0, psi0), coloured by settle time, failures marked, one panel per group as ``yp_plane.png``.
"""

from __future__ import annotations

import json
import math
from collections import Counter, defaultdict
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .spec import CampaignSpec, Scenario
from .store import Store

SETTLE = 'settling_time_0.05_s'
QUANTILES = (0.0, 0.05, 0.25, 0.5, 0.75, 0.95, 1.0)


def group_label(spec: CampaignSpec, row: dict[str, Any]) -> str:
    return ', '.join(f'{k}={row[k]}' for k in spec.grid) or 'all'


def _num(v: Any) -> float | None:
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None


def group_figures(rows: Sequence[dict[str, Any]], spec: CampaignSpec) -> dict[str, Any]:
    ok = [r for r in rows if r['status'] == 'ok']
    conv = [r for r in ok if r['converged']]
    settle = np.array([r[SETTLE] for r in conv], dtype=float)
    out: dict[str, Any] = {
        'scenarios': len(rows), 'ok': len(ok), 'errors': len(rows) - len(ok),
        'converged': len(conv),
        'converged_fraction': len(conv) / len(rows) if rows else None,
        'settle_time_s': ({f'p{int(q * 100)}': float(np.quantile(settle, q)) for q in QUANTILES}
                          | {'mean': float(settle.mean())}) if settle.size else None,
    }
    worst: dict[str, Any] = {}
    if conv:
        w = max(conv, key=lambda r: r[SETTLE])
        worst['latest_to_settle'] = _brief(w, spec)
    if ok:
        w = max(ok, key=lambda r: r['y_tail_max_m'])
        worst['farthest_at_end'] = _brief(w, spec)
        worst['largest_overshoot'] = _brief(max(ok, key=lambda r: r['overshoot_m'] or 0.0), spec)
    out['worst'] = worst
    for where in ('samples', 'steps'):
        v = [r[f'constraint_violations_at_{where}'] for r in ok
             if r[f'constraint_violations_at_{where}'] is not None]
        out[f'violations_at_{where}'] = ({'total': int(sum(v)),
                                          'runs_with_any': int(sum(1 for x in v if x))}
                                         if v else None)
    med = [r['mpc_solve_ms_median'] for r in ok if r['mpc_solve_ms_median'] is not None]
    if med:
        out['mpc_solve_ms'] = {
            'median_of_run_medians': float(np.median(med)),
            'max_p99': float(max(r['mpc_solve_ms_p99'] for r in ok if r['mpc_solve_ms_p99'])),
            'max': float(max(r['mpc_solve_ms_max'] for r in ok if r['mpc_solve_ms_max']))}
        out['mpc_samples'] = {k: int(sum(r[f'mpc_{k}'] or 0 for r in ok))
                              for k in ('optimal', 'best_feasible', 'fallback_zero')}
    wall = [r['run_wall_s'] for r in rows if _num(r['run_wall_s']) is not None]
    out['run_wall_s_mean'] = float(np.mean(wall)) if wall else None
    out['errors_by_message'] = dict(Counter(str(r['error']).split(':', 1)[0] + ':' +
                                            str(r['error']).split(':', 1)[-1][:120]
                                            for r in rows if r['status'] != 'ok'))
    out['where_not_converged'] = _where(rows, spec)
    return out


def _brief(r: dict[str, Any], spec: CampaignSpec) -> dict[str, Any]:
    keys = ['id', *spec.factor_names, SETTLE, 'y_tail_max_m', 'y_final_m', 'overshoot_m']
    return {k: r.get(k) for k in keys}


def _where(rows: Sequence[dict[str, Any]], spec: CampaignSpec, bins: int = 5) -> dict[str, Any]:
    """The converged fraction per quantile bin of each numeric random factor (only when some
    run did not converge)."""
    if all(r['converged'] for r in rows):
        return {}
    out: dict[str, Any] = {}
    for name in spec.random:
        vals = [(_num(r[name]), bool(r['converged'])) for r in rows]
        vals = [(v, c) for v, c in vals if v is not None]
        if len(vals) < bins:
            continue
        x = np.array([v for v, _ in vals])
        c = np.array([cc for _, cc in vals])
        edges = np.unique(np.quantile(x, np.linspace(0.0, 1.0, bins + 1)))
        if edges.size < 2:
            continue
        idx = np.clip(np.searchsorted(edges, x, side='right') - 1, 0, edges.size - 2)
        out[name] = [{'from': float(edges[i]), 'to': float(edges[i + 1]),
                      'runs': int(np.sum(idx == i)),
                      'converged_fraction': float(c[idx == i].mean()) if np.any(idx == i)
                      else None} for i in range(edges.size - 1)]
    return out


def _paired(rows: Sequence[dict[str, Any]], spec: CampaignSpec) -> dict[str, Any] | None:
    """MPC against constant Delta on the same initial condition (``delta_mode`` in the grid):
    pairs where both settled, how often the MPC settled first, the settle-time differences."""
    if set(spec.grid.get('delta_mode', ())) != {'mpc', 'constant'}:
        return None
    others = [k for k in spec.grid if k != 'delta_mode']
    by: dict[tuple[Any, ...], dict[str, dict[str, Any]]] = defaultdict(dict)
    for r in rows:
        key = (int(r['index']) // spec.n_grid, *(r[k] for k in others))
        by[key][str(r['delta_mode'])] = r
    both = [(p['mpc'], p['constant']) for p in by.values() if len(p) == 2]
    settled = [(m[SETTLE], c[SETTLE]) for m, c in both if m['converged'] and c['converged']]
    if not settled:
        return {'pairs': len(both), 'both_settled': 0}
    diff = np.array([c - m for m, c in settled])
    return {'pairs': len(both), 'both_settled': len(settled),
            'mpc_settles_first': int(np.sum(diff > 0.0)),
            'mpc_settles_first_fraction': float(np.mean(diff > 0.0)),
            'constant_minus_mpc_s': {'p5': float(np.quantile(diff, 0.05)),
                                     'p50': float(np.median(diff)),
                                     'p95': float(np.quantile(diff, 0.95)),
                                     'min': float(diff.min()), 'max': float(diff.max())},
            'only_mpc_settled': sum(1 for m, c in both if m['converged'] and not c['converged']),
            'only_constant_settled': sum(1 for m, c in both
                                         if c['converged'] and not m['converged'])}


def write_summary(store: Store, spec: CampaignSpec, scenarios: Sequence[Scenario],
                  report: Any = None) -> dict[str, Any]:
    """Compute the figures over the rows of ``scenarios`` and write the files of the module
    docstring; returns the summary document."""
    wanted = {s.id for s in scenarios}
    rows = [r for r in store.rows() if str(r['id']) in wanted]
    groups: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for r in rows:
        groups[group_label(spec, r)].append(r)
    doc: dict[str, Any] = {
        'spec': spec.name, 'spec_sha256': spec.digest(), 'engine': spec.engine,
        'scenarios_in_spec': spec.n_scenarios, 'scenarios_asked': len(scenarios),
        'rows': len(rows), 'settle_band_m': 0.05,
        'duration_s': spec.config(scenarios[0]).duration if scenarios else None,
        'groups': {g: group_figures(rs, spec) for g, rs in sorted(groups.items())},
    }
    paired = _paired(rows, spec)
    if paired:
        doc['mpc_vs_constant'] = paired
    if report is not None and report.ran:
        doc['this_invocation'] = {'ran': report.ran, 'skipped': report.skipped,
                                  'errors': report.errors, 'wall_s': report.wall_s,
                                  'workers': report.workers, 'runs_per_s': report.runs_per_s}
    (store.out / 'summary.json').write_text(json.dumps(doc, indent=2) + '\n')
    (store.out / 'summary.md').write_text(format_summary(doc) + '\n')
    if rows:
        try:
            write_figures(store, spec, groups)
        except ImportError:  # pragma: no cover - matplotlib is in requirements.txt
            pass
    return doc


def _f(v: Any, nd: int = 2) -> str:
    if v is None:
        return '-'
    if isinstance(v, float):
        return f'{v:.{nd}f}'
    return str(v)


def format_summary(doc: dict[str, Any]) -> str:
    """summary.md: the figures as text tables."""
    lines = [f"# Campaign {doc['spec']} ({doc['rows']} of {doc['scenarios_in_spec']} scenarios, "
             f"engine {doc['engine']}, {_f(doc['duration_s'], 0)} s each)", '',
             '| group | runs | errors | converged | fraction | settle p5/p50/p95/max [s] | '
             'violations samples/steps (runs) | solve ms median/p99max |',
             '|---|---|---|---|---|---|---|---|']
    for g, m in doc['groups'].items():
        st = m['settle_time_s']
        settle = '/'.join(_f(st[k], 1) for k in ('p5', 'p50', 'p95', 'p100')) if st else '-'
        vs, vt = m['violations_at_samples'], m['violations_at_steps']
        viol = (f"{vs['total'] if vs else '-'}/{vt['total'] if vt else '-'} "
                f"({vs['runs_with_any'] if vs else '-'}/{vt['runs_with_any'] if vt else '-'})")
        sm = m.get('mpc_solve_ms')
        solve = f"{_f(sm['median_of_run_medians'])}/{_f(sm['max_p99'])}" if sm else '-'
        lines.append(f"| {g} | {m['scenarios']} | {m['errors']} | {m['converged']} | "
                     f"{_f(m['converged_fraction'], 4)} | {settle} | {viol} | {solve} |")
    lines.append('')
    for g, m in doc['groups'].items():
        lines.append(f'## {g}')
        for k, w in m['worst'].items():
            lines.append(f'- worst ({k}): {json.dumps(w)}')
        if m['errors_by_message']:
            lines.append(f"- errors: {json.dumps(m['errors_by_message'])}")
        for name, bins in m['where_not_converged'].items():
            cells = ', '.join(f"[{_f(b['from'])}, {_f(b['to'])}]: {_f(b['converged_fraction'], 3)}"
                              for b in bins)
            lines.append(f'- converged fraction by {name}: {cells}')
        lines.append('')
    pv = doc.get('mpc_vs_constant')
    if pv and pv.get('both_settled'):
        d = pv['constant_minus_mpc_s']
        lines.append(f"MPC against constant Delta on the same initial condition: {pv['pairs']} "
                     f"pairs, both settled in {pv['both_settled']}; the MPC settled first in "
                     f"{pv['mpc_settles_first']} ({_f(pv['mpc_settles_first_fraction'], 3)}); "
                     f"constant minus MPC settle time p5/p50/p95 = {_f(d['p5'], 1)}/"
                     f"{_f(d['p50'], 1)}/{_f(d['p95'], 1)} s (min {_f(d['min'], 1)}, max "
                     f"{_f(d['max'], 1)}); only the MPC settled: {pv['only_mpc_settled']}, only "
                     f"the constant: {pv['only_constant_settled']}.")
        lines.append('')
    inv = doc.get('this_invocation')
    if inv:
        lines.append(f"This invocation: {inv['ran']} runs in {_f(inv['wall_s'], 1)} s on "
                     f"{inv['workers']} workers ({_f(inv['runs_per_s'], 3)} runs/s), "
                     f"{inv['skipped']} skipped as done.")
    return '\n'.join(lines)


#: panels at most in the per-group figures (yp_plane.png, convergence.png); a larger grid shows
#: its first groups (in the order of summary.md) and says so in the figure's title
MAX_PANELS = 48
#: groups at most with a legend of their own in settle_times.png; more: a colour bar
MAX_LEGEND = 10
#: the colour map of the groups beyond the 10 colours of tab10
GROUP_CMAP = 'viridis'


def panel_grid(n: int) -> tuple[int, int]:
    """(rows, columns) of small multiples for ``n`` panels: one row up to 4, else about
    square (at most 8 columns)."""
    if n <= 4:
        return 1, max(n, 1)
    ncols = min(8, math.ceil(math.sqrt(n)))
    return math.ceil(n / ncols), ncols


def group_colours(names: Sequence[str]) -> dict[str, Any]:
    """A colour per group: tab10's up to 10 groups, else ``GROUP_CMAP`` sampled evenly."""
    import matplotlib
    if len(names) <= 10:
        cmap = matplotlib.colormaps['tab10']
        return {g: cmap(i) for i, g in enumerate(names)}
    cmap = matplotlib.colormaps[GROUP_CMAP]
    return {g: cmap(i / (len(names) - 1)) for i, g in enumerate(names)}


def write_figures(store: Store, spec: CampaignSpec,
                  groups: dict[str, list[dict[str, Any]]]) -> list[Path]:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    paths: list[Path] = []
    names = sorted(groups)
    colours = group_colours(names)
    shown = names[:MAX_PANELS]
    more = (f' - the first {len(shown)} of {len(names)} groups (all in summary.md)'
            if len(shown) < len(names) else '')
    nrows, ncols = panel_grid(len(shown))
    few = len(shown) <= 4  # few panels: a zoom inset and a colour bar each, tight_layout
    w, h = (5.5, 4.8) if few else (4.2, 3.6)

    def finish(fig: Any) -> None:
        # tight_layout over many panels took minutes on a busy machine: fixed margins instead
        if few:
            fig.tight_layout()
        else:
            fig.subplots_adjust(left=0.06, right=0.97, bottom=0.06, top=0.93, wspace=0.3,
                                hspace=0.45)

    # trajectories in the (y, psi) plane
    fig, axes = plt.subplots(nrows, ncols, figsize=(w * ncols, h * nrows), squeeze=False,
                             sharey=True)
    for ax in axes.flat[len(shown):]:
        ax.set_visible(False)
    for ax, g in zip(axes.flat, shown):
        ids = [str(r['id']) for r in groups[g] if r['status'] == 'ok']
        traces = store.load_traces(ids)
        conv = {str(r['id']): bool(r['converged']) for r in groups[g]}
        zoom = ax.inset_axes((0.04, 0.04, 0.34, 0.3)) if few else None  # near the equilibrium
        for sid, tr in traces.items():
            psi = np.array(tr['psi'], dtype=float)
            y = np.array(tr['y'], dtype=float)
            jump = np.nonzero(np.abs(np.diff(psi)) > math.pi)[0]
            psi = np.insert(psi, jump + 1, np.nan)  # no line across the +-pi wrap
            y = np.insert(y, jump + 1, np.nan)
            colour = colours[g] if conv.get(sid, False) else 'k'
            ax.plot(y, psi, lw=0.6, alpha=0.6, color=colour)
            ax.plot(y[:1], psi[:1], '.', ms=3, color='gray')
            if zoom is not None:
                zoom.plot(y, psi, lw=0.6, alpha=0.6, color=colour)
                zoom.plot(y[-1:], psi[-1:], '.', ms=3, color=colour)
        for a in (ax, zoom) if zoom is not None else (ax,):
            a.plot([0.0], [0.0], '*', ms=12 if a is ax else 8, color='gold', mec='k',
                   zorder=5, label='equilibrium (0, 0)')
        if zoom is not None:
            zoom.set_xlim(-3.0, 3.0)
            zoom.set_ylim(-0.6, 0.6)
            zoom.tick_params(labelsize=6)
            zoom.set_title('|y| < 3 m (dots: end)', fontsize=7)
            zoom.grid(True, alpha=0.3)
        ax.set_title(f'{g}: {len(traces)} trajectories (black: not converged)', fontsize=9)
        ax.set_xlabel('cross-track error y [m]')
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc='upper right')
    for row in axes:
        row[0].set_ylabel('heading psi - chi_p [rad]')
    fig.suptitle(f'{spec.name}: trajectories in the (y, psi) plane (dots: start){more}')
    finish(fig)
    paths.append(store.out / 'yp_plane.png')
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    # settle-time distributions
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2))
    all_t = [r[SETTLE] for g in names for r in groups[g] if r['status'] == 'ok' and r['converged']]
    overlay = len(names) <= MAX_LEGEND  # one histogram per group; else all groups pooled
    if all_t:
        bins = np.linspace(0.0, max(all_t) * 1.02, 40)
        if not overlay:
            ax1.hist(all_t, bins=bins, alpha=0.7, color='tab:blue',
                     label=f'all {len(names)} groups (n={len(all_t)})')
        for g in names:
            t = np.sort([r[SETTLE] for r in groups[g] if r['status'] == 'ok' and r['converged']])
            if not t.size:
                continue
            if overlay:
                ax1.hist(t, bins=bins, alpha=0.5, color=colours[g], label=f'{g} (n={t.size})')
            ax2.step(t, np.arange(1, t.size + 1) / len(groups[g]), where='post',
                     color=colours[g], label=g)
    ax1.set_xlabel('settle time into |y| < 0.05 m [s]')
    ax1.set_ylabel('runs')
    if all_t:
        ax1.legend(fontsize=8)
        if overlay:
            ax2.legend(fontsize=8)
    if not overlay:  # a colour per group: the colour bar gives its place in summary.md
        import matplotlib.cm as cm
        import matplotlib.colors as mcolors
        sm = cm.ScalarMappable(norm=mcolors.Normalize(1, len(names)), cmap=GROUP_CMAP)
        fig.colorbar(sm, ax=ax2, label='group (its row in summary.md)')
    ax1.grid(True, alpha=0.3)
    ax2.set_xlabel('settle time [s]')
    ax2.set_ylabel('fraction of runs settled (of all runs)')
    ax2.set_ylim(0.0, 1.02)
    ax2.grid(True, alpha=0.3)
    fig.suptitle(f'{spec.name}: settle-time distribution')
    fig.tight_layout()
    paths.append(store.out / 'settle_times.png')
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    # where it converges, over the initial (y0, psi0)
    if 'y0' in spec.factor_names and 'psi0' in spec.factor_names:
        fig, axes = plt.subplots(nrows, ncols, figsize=(w * ncols, h * nrows), squeeze=False)
        for ax in axes.flat[len(shown):]:
            ax.set_visible(False)
        vmax = max(all_t) if all_t else 1.0
        for ax, g in zip(axes.flat, shown):
            rs = groups[g]
            good = [r for r in rs if r['status'] == 'ok' and r['converged']]
            bad = [r for r in rs if not (r['status'] == 'ok' and r['converged'])]
            sc = ax.scatter([r['y0'] for r in good], [r['psi0'] for r in good],
                            c=[r[SETTLE] for r in good], s=6, cmap='viridis', vmin=0.0,
                            vmax=vmax)
            if bad:
                ax.scatter([r['y0'] for r in bad], [r['psi0'] for r in bad], marker='x',
                           s=20, color='red', label=f'not converged ({len(bad)})')
                ax.legend(fontsize=7)
            ax.set_title(f'{g}: {len(good)}/{len(rs)} converged', fontsize=9)
            ax.set_xlabel('y(0) [m]')
            ax.set_ylabel('psi(0) - chi_p [rad]')
            if few:
                fig.colorbar(sc, ax=ax, label='settle time [s]')
        if more:
            fig.suptitle(f'{spec.name}: convergence over (y0, psi0){more}')
        finish(fig)
        if not few:  # one colour bar for all panels (the same scale: 0 to the latest settle)
            fig.colorbar(sc, ax=axes.ravel().tolist(), label='settle time [s]', fraction=0.02,
                         pad=0.01)
        paths.append(store.out / 'convergence.png')
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)
    return paths
