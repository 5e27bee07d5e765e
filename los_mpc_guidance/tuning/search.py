"""The search: an Optuna study over K_y, K_Delta, K_mu (log scale) and H_p, on a Dask cluster.

Multi-objective (minimise the mean settle time, the largest overshoot and the control effort
of :mod:`.evaluate`), constrained (every run settles, no violation of (11)-(12)), sampled by
NSGA-II or TPE with the spec's seed. The paper's weights are the first trial
(``study.enqueue_trial``). Ask-and-tell: ``in_flight`` trials are evaluated at once on the
cluster, and trials are told **in the order they were asked**, so the study sees the same
history at every ask and the same spec and seed give the same trials, however the runs are
spread over the workers.

The local cluster listens on 127.0.0.1 only (scheduler, workers, nannies), with no dashboard:
single-threaded worker processes, two by default.
"""

from __future__ import annotations

import contextlib
import logging
import os
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Callable, Iterator

from ..errors import TuneSpecError
from .evaluate import Evaluation, collect, submit_evaluation
from .spec import TuneSpec, Weights

OBJECTIVES = ('settle_mean_s', 'overshoot_max_m', 'effort_mean_m')


@contextlib.contextmanager
def connect(scheduler: str | None = None, n_workers: int = 2) -> Iterator[Any]:
    """A ``distributed.Client``: the campaign runner's (:func:`..campaign.runner.connect`: to
    ``scheduler`` if given, else a LocalCluster of ``n_workers`` single-threaded worker processes
    on 127.0.0.1, no dashboard), with dask's INFO lines (connections opened and closed) quiet."""
    from ..campaign.runner import connect as cluster

    for name in ['distributed', *[n for n in logging.root.manager.loggerDict
                                  if n.startswith('distributed.')]]:
        logging.getLogger(name).setLevel(logging.WARNING)
    if scheduler is None and n_workers < 1:
        raise TuneSpecError(f'--workers: {n_workers} must be >= 1')
    os.environ.setdefault('DASK_LOGGING__DISTRIBUTED', 'warning')  # the workers' INFO lines
    with cluster(scheduler, n_workers, silence_logs=logging.ERROR) as client:
        yield client


@dataclass
class TrialRecord:
    """One trial: its number, where its point came from, its evaluation and its Optuna state."""

    number: int
    source: str  # 'paper' (the enqueued reference) or the sampler's name
    evaluation: Evaluation
    state: str  # 'COMPLETE' or 'FAIL'
    pareto: bool = False

    @property
    def weights(self) -> Weights:
        return self.evaluation.weights


@dataclass
class TuneResult:
    """What a search gives: every trial in order, the Pareto front, the paper's trial, the
    pick (the lowest mean settle time among the feasible trials with overshoot <= the bound),
    and where the time went."""

    spec: TuneSpec
    trials: list[TrialRecord]
    workers: int
    wall_s: float
    study: Any = field(repr=False, default=None)
    interrupted: bool = False  # Ctrl-C (or SIGTERM in the command): the trials told so far

    @property
    def paper(self) -> TrialRecord:
        return next(t for t in self.trials if t.source == 'paper')

    @property
    def pareto(self) -> list[TrialRecord]:
        return [t for t in self.trials if t.pareto]

    @property
    def pick(self) -> TrialRecord | None:
        """Among the feasible trials with overshoot <= ``objective.overshoot_max_m``: the lowest
        mean settle time (then overshoot, then effort, then the trial number)."""
        ok = [t for t in self.trials if t.evaluation.feasible
              and t.evaluation.overshoot_max_m <= self.spec.overshoot_max_m]
        if not ok:
            return None
        return min(ok, key=lambda t: (*t.evaluation.values, t.number))


def make_sampler(spec: TuneSpec) -> Any:
    import optuna

    s = spec.study
    if s.sampler == 'nsga2':
        return optuna.samplers.NSGAIISampler(population_size=s.population, seed=s.seed)
    return optuna.samplers.TPESampler(seed=s.seed, multivariate=True, constant_liar=True,
                                      n_startup_trials=s.startup_trials)


def distributions(spec: TuneSpec) -> dict[str, Any]:
    from optuna.distributions import FloatDistribution, IntDistribution

    out: dict[str, Any] = {}
    for name, r in spec.search.items():
        out[name] = (IntDistribution(int(r.low), int(r.high)) if r.integer
                     else FloatDistribution(r.low, r.high, log=r.log))
    return out


def run_search(spec: TuneSpec, client: Any,
               on_trial: Callable[[TrialRecord, int], None] | None = None) -> TuneResult:
    """Run ``spec.study.trials`` trials (the paper's first) with their runs on ``client``.
    ``on_trial(record, budget)`` is called as each trial is told (progress lines).

    A KeyboardInterrupt ends the search: the result holds the trials told until then
    (``interrupted``; the trials in flight are cancelled), the paper's first among them."""
    import optuna
    from optuna.trial import TrialState

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    t0 = time.perf_counter()
    study = optuna.create_study(directions=['minimize'] * len(OBJECTIVES),
                                sampler=make_sampler(spec), study_name='los_mpc_tune')
    study.enqueue_trial(Weights.paper().as_dict(), user_attrs={'source': 'paper'})
    dists = distributions(spec)
    budget = spec.study.trials
    queue: deque[tuple[Any, Weights, list[Any]]] = deque()
    records: list[TrialRecord] = []
    asked = 0
    interrupted = False
    try:
        while queue or asked < budget:
            while asked < budget and len(queue) < spec.study.in_flight:
                trial = study.ask(dists)
                p = trial.params
                w = Weights(float(p['k_y']), float(p['k_delta']), float(p['k_mu']),
                            int(p['horizon']))
                queue.append((trial, w, submit_evaluation(client, spec, w, str(trial.number))))
                asked += 1
            trial, w, futures = queue.popleft()  # in the order asked: a deterministic history
            ev = collect(futures, spec, w)
            source = trial.user_attrs.get('source', spec.study.sampler)
            trial.set_user_attr('source', source)
            trial.set_user_attr('reason', ev.reason())
            if ev.failed:
                study.tell(trial, state=TrialState.FAIL)
                state = 'FAIL'
            else:
                for k, v in ev.constraints.items():
                    trial.set_constraint(k, v)
                study.tell(trial, list(ev.values))
                state = 'COMPLETE'
            rec = TrialRecord(trial.number, source, ev, state)
            records.append(rec)
            if on_trial is not None:
                on_trial(rec, budget)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        with contextlib.suppress(Exception):
            client.cancel([f for _, _, fs in queue for f in fs])
    front = {t.number for t in study.best_trials}
    for r in records:
        r.pareto = r.number in front and r.evaluation.feasible
    workers = len(client.scheduler_info().get('workers', {}))
    return TuneResult(spec, records, workers, time.perf_counter() - t0, study, interrupted)
