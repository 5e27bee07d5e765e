"""A campaign's output folder: its spec, the rows done so far, the traces kept.

Layout of ``--out DIR``:

- ``spec.json``: the validated spec document (canonical JSON) and ``spec.sha256``, its hash;
  a folder holding another spec's hash is refused (:class:`CampaignError`);
- ``results.csv``: the table, one row per finished scenario (``ok`` or ``error``) in the order
  they finished, appended and flushed (fsync) as each one completes, so an interrupt loses at
  most the scenarios in flight. A last line cut short by a kill is dropped on the next open;
- ``traces/<id>.npz``: ``t, y, psi, delta`` of the first ``traces.count`` scenarios, written
  before their row (a row implies its trace).

CSV cells: empty for null, ``true``/``false``, numbers as Python's ``repr`` (they read back to
the same float), text on one line.
"""

from __future__ import annotations

import csv
import io
import json
import os
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from ..errors import CampaignError
from .spec import CampaignSpec

RESULTS = 'results.csv'


def encode(v: Any) -> str:
    if v is None:
        return ''
    if isinstance(v, bool):
        return 'true' if v else 'false'
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, np.floating):
        return repr(float(v))
    return ' '.join(str(v).split())  # one line


def decode(s: str) -> Any:
    if s == '':
        return None
    if s == 'true':
        return True
    if s == 'false':
        return False
    try:
        return int(s)
    except ValueError:
        pass
    try:
        return float(s)
    except ValueError:
        return s


class Store:
    """The output folder of one spec (see the module docstring)."""

    def __init__(self, out: Path, spec: CampaignSpec, columns: list[str]) -> None:
        self.out = Path(out)
        self.spec = spec
        self.columns = columns
        self.path = self.out / RESULTS
        self.traces = self.out / 'traces'
        self._done: dict[str, str] = {}  # id -> status
        self._open()

    def _open(self) -> None:
        digest = self.spec.digest()
        self.out.mkdir(parents=True, exist_ok=True)
        hpath = self.out / 'spec.sha256'
        if hpath.exists():
            have = hpath.read_text().strip()
            if have != digest:
                raise CampaignError(
                    f'{self.out} holds the results of another spec (sha256 {have[:12]}..., see '
                    f'{self.out / "spec.json"}); this spec is {digest[:12]}...: use another '
                    '--out folder, or the same spec to resume')
        else:
            (self.out / 'spec.json').write_text(
                json.dumps(self.spec.document, indent=2, sort_keys=True) + '\n')
            hpath.write_text(digest + '\n')
        self.traces.mkdir(exist_ok=True)
        if not self.path.exists() or self.path.stat().st_size == 0:
            with self.path.open('w', newline='') as f:
                csv.writer(f, lineterminator='\n').writerow(self.columns)
                f.flush()
                os.fsync(f.fileno())
            return
        self._repair()
        for row in self.rows():
            self._done[str(row['id'])] = str(row['status'])

    def _repair(self) -> None:
        """Drop a last line cut short (no newline at the end: a kill while writing)."""
        data = self.path.read_bytes()
        if data.endswith(b'\n'):
            header = data.split(b'\n', 1)[0].decode()
            if next(csv.reader([header])) != self.columns:
                raise CampaignError(f'{self.path}: its header does not match this spec\'s '
                                    'columns; use another --out folder')
            return
        keep = data[:data.rfind(b'\n') + 1]
        with self.path.open('wb') as f:
            f.write(keep)
            f.flush()
            os.fsync(f.fileno())

    def drop_errors(self) -> int:
        """Remove the rows of failed scenarios (``--retry-errors``: they run again), rewriting
        the table atomically; returns how many."""
        rows = self.rows()
        keep = [r for r in rows if r['status'] == 'ok']
        if len(keep) == len(rows):
            return 0
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator='\n')
        w.writerow(self.columns)
        for r in keep:
            w.writerow([encode(r.get(k)) for k in self.columns])
        tmp = self.path.with_suffix('.csv.tmp')
        with tmp.open('w', newline='') as f:
            f.write(buf.getvalue())
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, self.path)
        self._done = {str(r['id']): 'ok' for r in keep}
        return len(rows) - len(keep)

    def rows(self) -> list[dict[str, Any]]:
        """Every row written so far, decoded."""
        text = self.path.read_text()
        reader = csv.reader(io.StringIO(text))
        header = next(reader, None)
        if header != self.columns:
            raise CampaignError(f'{self.path}: its header does not match this spec\'s columns')
        out = []
        for n, cells in enumerate(reader, start=2):
            if len(cells) != len(header):
                raise CampaignError(f'{self.path}:{n}: {len(cells)} cells, the header has '
                                    f'{len(header)}')
            out.append({k: decode(c) for k, c in zip(header, cells)})
        return out

    def done(self) -> dict[str, str]:
        """id -> status of every scenario with a row."""
        return dict(self._done)

    def append(self, row: dict[str, Any], trace: dict[str, np.ndarray] | None = None) -> bool:
        """Write one finished scenario (its trace first); False if it has a row already."""
        sid = str(row['id'])
        if sid in self._done:
            return False
        if trace is not None:
            tmp = self.traces / f'{sid}.tmp.npz'
            np.savez(tmp, **trace)
            os.replace(tmp, self.traces / f'{sid}.npz')
        buf = io.StringIO()
        csv.writer(buf, lineterminator='\n').writerow([encode(row.get(k)) for k in self.columns])
        with self.path.open('a', newline='') as f:
            f.write(buf.getvalue())
            f.flush()
            os.fsync(f.fileno())
        self._done[sid] = str(row['status'])
        return True

    def load_traces(self, ids: Iterable[str]) -> dict[str, dict[str, np.ndarray]]:
        out = {}
        for sid in ids:
            p = self.traces / f'{sid}.npz'
            if p.exists():
                with np.load(p) as z:
                    out[sid] = {k: z[k] for k in z.files}
        return out
