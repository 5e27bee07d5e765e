"""CasADi functions as native code, evaluated through numpy buffers (ROS-free).

:class:`Buffered` binds numpy arrays to a CasADi ``Function``'s ``buffer()``, so a call is the
evaluation alone (no keyword call, no ``DM`` conversions); :func:`native` compiles a function to
C once per machine (cached on disk under :func:`native_cache_dir`), the same operations and so
the same numbers as CasADi's virtual machine. Used by the MPC's ``buffered`` backend
(:mod:`.mpc_backend`) and the compiled engine (:mod:`.fast_engine`).
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import threading
from pathlib import Path
from typing import Callable

import casadi as ca
import numpy as np


class Buffered:
    """A CasADi ``Function`` evaluated through its ``buffer()``: inputs and outputs are numpy
    arrays bound once (dense, column-major), so a call is the evaluation alone."""

    def __init__(self, f: ca.Function) -> None:
        self.f = f
        self.buf, self._trigger = f.buffer()
        self.args = [np.zeros(f.nnz_in(i)) for i in range(f.n_in())]
        self.res = [np.zeros(f.nnz_out(i)) for i in range(f.n_out())]
        for i, a in enumerate(self.args):
            self.buf.set_arg(i, memoryview(a))
        for i, r in enumerate(self.res):
            self.buf.set_res(i, memoryview(r))

    def __call__(self) -> None:
        self._trigger()


#: compile the engine's functions to native code (C through ``cc``, cached on disk); set
#: ``LOS_MPC_NATIVE=0`` to evaluate them in CasADi's virtual machine instead (the same numbers)
NATIVE_FLAGS = ('-O1', '-shared', '-fPIC')


def native_cache_dir() -> Path:
    """Where compiled functions are kept: ``$LOS_MPC_CACHE`` or ``~/.cache/los_mpc_guidance``."""
    base = os.environ.get('LOS_MPC_CACHE') or os.path.join(
        os.environ.get('XDG_CACHE_HOME') or os.path.expanduser('~/.cache'), 'los_mpc_guidance')
    return Path(base) / 'native'


#: how each function of this process is evaluated: name -> 'native' or why it is not
native_status: dict[str, str] = {}


def native(f: ca.Function, cached_only: bool = False) -> ca.Function:
    """``f`` as native code: CasADi generates C for it, ``cc`` compiles it once into the cache
    (keyed by a hash of the code, the flags and CasADi's version), and later builds load it.
    C of the same operations gives the same numbers as CasADi's virtual machine (a test checks
    it), 3 to 4 times faster here. Without a compiler, with ``LOS_MPC_NATIVE=0`` or if the
    compilation fails, ``f`` itself (the virtual machine) is returned; with ``cached_only``
    also when it is not compiled yet (nothing is compiled: see :func:`native_in_background`)."""
    name = f.name()
    if os.environ.get('LOS_MPC_NATIVE', '1') == '0':
        native_status[name] = 'virtual machine (LOS_MPC_NATIVE=0)'
        return f
    cc = shutil.which(os.environ.get('CC', 'cc'))
    if cc is None:
        native_status[name] = 'virtual machine (no C compiler)'
        return f
    src, path = _source(f)
    if not path.exists() and cached_only:
        native_status[name] = 'virtual machine (not compiled yet)'
        _sources[id(f)] = (src, path)
        return f
    if not path.exists():
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryDirectory(dir=path.parent) as tmp:
                c_file = Path(tmp) / f'{name}.c'
                c_file.write_text(src)
                so = Path(tmp) / f'{name}.so'
                subprocess.run([cc, *NATIVE_FLAGS, str(c_file), '-o', str(so), '-lm'],
                               check=True, capture_output=True, timeout=600)
                os.replace(so, path)  # atomic: a concurrent build finds a whole file or none
        except (OSError, subprocess.SubprocessError) as err:
            native_status[name] = f'virtual machine (compiling failed: {err})'
            return f
    try:
        g = ca.external(name, str(path))
    except RuntimeError as err:
        native_status[name] = f'virtual machine (loading failed: {err})'
        return f
    native_status[name] = 'native'
    return g


def native_in_background(f: ca.Function, done: Callable[[ca.Function], None]
                         ) -> threading.Thread:
    """Compile ``f`` (:func:`native`) on a daemon thread and call ``done(g)`` there with the
    native function once it is loaded (not called if ``f`` stays on the virtual machine: the
    reason is in :data:`native_status`). The compiler runs in a session of its own and puts
    its result into the cache itself, so a process that ends first (a short run, a test) still
    leaves the compiled code for the next one."""
    def run() -> None:
        name = f.name()
        cc = shutil.which(os.environ.get('CC', 'cc'))
        if os.environ.get('LOS_MPC_NATIVE', '1') == '0' or cc is None:
            native(f)  # says why in native_status
            return
        src, path = _sources.pop(id(f), None) or _source(f)
        if not path.exists():
            try:
                path.parent.mkdir(parents=True, exist_ok=True)
                tmp = Path(tempfile.mkdtemp(dir=path.parent))
                (tmp / f'{name}.c').write_text(src)
                so = tmp / f'{name}.so'
                script = ('"$0" "$@" && mv -f "$SO" "$DEST"; rm -rf "$TMP"')
                # niced: a planner node runs meanwhile, on the virtual machine
                subprocess.run(['nice', '-n', '19', 'sh', '-c', script, cc, *NATIVE_FLAGS,
                                str(tmp / f'{name}.c'), '-o', str(so), '-lm'], check=True,
                               capture_output=True, timeout=600, start_new_session=True,
                               env={**os.environ, 'SO': str(so), 'DEST': str(path),
                                    'TMP': str(tmp)})
            except (OSError, subprocess.SubprocessError) as err:
                native_status[name] = f'virtual machine (compiling failed: {err})'
                return
        g = native(f)
        if native_status.get(name) == 'native':
            done(g)
    t = threading.Thread(target=run, name=f'native:{f.name()}', daemon=True)
    t.start()
    return t


#: C code generated by ``native(f, cached_only=True)`` for a compilation that may follow
_sources: dict[int, tuple[str, Path]] = {}


def _source(f: ca.Function) -> tuple[str, Path]:
    """The C code of ``f`` and where its compiled library is cached."""
    name = f.name()
    gen = ca.CodeGenerator(name, {'with_header': False})
    gen.add(f)
    src = gen.dump()
    key = hashlib.sha256('\0'.join([src, ' '.join(NATIVE_FLAGS), ca.__version__]).encode())
    return src, native_cache_dir() / f'{name}_{key.hexdigest()[:24]}.so'


def dense(f: ca.Function) -> ca.Function:
    """``f`` rebuilt from its SX expressions with every output dense (the same arithmetic)."""
    sx_in = f.sx_in()
    outs = [ca.densify(o) for o in f.call(sx_in)]
    return ca.Function(f.name() + '_dense', sx_in, outs, {'cse': False})


__all__ = ['Buffered', 'NATIVE_FLAGS', 'dense', 'native', 'native_cache_dir',
           'native_in_background', 'native_status']
