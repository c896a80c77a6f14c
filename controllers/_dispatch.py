"""The compiled dispatch of the control laws: how a kernel calls a law's ``update``.

How the env's frame kernel reaches a law (:func:`kernel_law`): the laws shipped in
``controllers`` (:data:`BUILTIN_LAWS`) are compiled into the kernel together, once, and
picked by their index at run time (:func:`call_law` on an integer is a switch over their
updates, each a direct, statically linked call): one compiled frame kernel serves every
registered id. A law registered from elsewhere gets a token (:class:`Law`) whose numba type
(:class:`LawType`) names the law and a digest of its module's source; :func:`call_law` is
overloaded on that type to call the law's ``update``, so a kernel that takes the token is
compiled once for that law and cached on disk like any other kernel (the token's type is
the same in every process; a change of the law's file changes the type: a fresh compile).
"""

from __future__ import annotations

import hashlib
import importlib
import inspect
import sys

from numba import njit
from numba.core import types
from numba.extending import NativeValue, models, overload, register_model, typeof_impl, unbox

from rrr3_gym._jit import JIT
from rrr3_gym.errors import InvalidInputError

__all__ = [
    "UPDATE_SIGNATURE",
    "BUILTIN_LAWS",
    "Law",
    "LawType",
    "token_of",
    "token_module",
    "kernel_law",
    "call_law",
    "update_batch",
]

UPDATE_SIGNATURE = (
    "update(cfg, st, i, t, measured, reference, position_error) -> (tau0, tau1, tau2, status) "
    "with measured = (theta, theta_dot, theta_ddot, tau_prev, pose) and reference = "
    "(theta_d, theta_dot_d, theta_ddot_d)"
)
"""The compiled update of a law (see :mod:`controllers._base`)."""


class LawType(types.Dummy):
    """numba type of a :class:`Law` token: one per law (name + source digest)."""

    def __init__(self, law: str, digest: str) -> None:
        self.law = law
        self.digest = digest
        super().__init__(name=f"Law({law}:{digest})")


class Law:
    """The token the kernels are specialized on (its numba type is :class:`LawType`)."""

    def __init__(self, name: str, digest: str) -> None:
        self.name = name
        self.digest = digest
        # read by numba's dispatcher on every call (the typeof_impl fallback costs ~5 us)
        self._numba_type_ = LawType(name, digest)

    def __repr__(self) -> str:
        return f"Law({self.name!r})"

    def __reduce__(self):
        # copies and pickles of an env carry the token by its module's import name (a
        # module object cannot be pickled); the same token object comes back
        return (_token_by_name, (self.name,))


@typeof_impl.register(Law)
def _typeof_law(val, c):
    return LawType(val.name, val.digest)


register_model(LawType)(models.OpaqueModel)


@unbox(LawType)
def _unbox_law(typ, obj, c):
    return NativeValue(c.context.get_dummy_value())


def _source_digest(module) -> str:
    try:
        source = inspect.getsource(module)
    except (OSError, TypeError):
        source = repr(sorted(vars(module)))
    return hashlib.sha1(source.encode()).hexdigest()[:12]


_TOKENS: dict[str, Law] = {}


def token_of(module) -> Law:
    """The kernel token of a law module (one per module: its import name and the digest of
    its source)."""
    name = module.__name__
    token = _TOKENS.get(name)
    if token is None or token_module(token) is not module:
        token = _TOKENS[name] = Law(name, _source_digest(module))
        token.module = module
    return token


def _token_by_name(module_name: str) -> Law:
    """The token of the law module ``module_name`` (unpickling a :class:`Law`)."""
    import importlib

    return token_of(importlib.import_module(module_name))


def token_module(token: Law):
    return getattr(token, "module", None)


BUILTIN_LAWS = (
    "controllers.torque",
    "controllers.external",
    "controllers.pid",
    "controllers.afc",
    "controllers.afcail",
    "controllers.ctc",
    "controllers.adrc",
)
"""The law modules compiled into the kernels together (:func:`kernel_law` gives their index)."""


def kernel_law(module):
    """What a kernel taking a law is called with for the law ``module``: its index in
    :data:`BUILTIN_LAWS` (one compiled kernel for all of them), or its :func:`token_of`."""
    name = getattr(module, "__name__", None)
    if name in BUILTIN_LAWS and sys.modules.get(name) is module:
        return BUILTIN_LAWS.index(name)
    return token_of(module)


def call_law(law, cfg, st, i, t, measured, reference, position_error):
    """In compiled code: the ``update`` of the law whose token is ``law`` for robot ``i`` at
    ``t`` [s]: ``measured`` = (theta, theta_dot, theta_ddot, tau_prev, pose), ``reference`` =
    (theta_d, theta_dot_d, theta_ddot_d) (3-tuples; see :data:`UPDATE_SIGNATURE`)."""
    raise NotImplementedError("call_law is only callable from numba-compiled code")


@overload(call_law, jit_options=JIT)
def _overload_call_law(law, cfg, st, i, t, measured, reference, position_error):
    if isinstance(law, types.Integer):
        return _builtin_switch()
    if not isinstance(law, LawType):
        return None
    update = _update_of(law)

    def impl(law, cfg, st, i, t, measured, reference, position_error):
        return update(cfg, st, i, t, measured, reference, position_error)

    return impl


def _builtin_switch():
    """The implementation of :func:`call_law` on an index of :data:`BUILTIN_LAWS`."""
    u0, u1, u2, u3, u4, u5, u6 = (importlib.import_module(m).update for m in BUILTIN_LAWS)

    def impl(law, cfg, st, i, t, measured, reference, position_error):
        args = (cfg, st, i, t, measured, reference, position_error)
        if law == 0:
            return u0(*args)
        if law == 1:
            return u1(*args)
        if law == 2:
            return u2(*args)
        if law == 3:
            return u3(*args)
        if law == 4:
            return u4(*args)
        if law == 5:
            return u5(*args)
        return u6(*args)

    return impl


def _update_of(law: LawType):
    module = importlib.import_module(law.law)
    if token_of(module).digest != law.digest:
        raise InvalidInputError(f"the source of law module {law.law!r} changed since {law}")
    return module.update


@njit(**JIT)
def update_batch(law, cfg, st, t, measured, reference, pe, out, status):
    """The law's update for every robot i: ``measured`` = (theta, theta_dot, theta_ddot,
    tau_prev, pose) and ``reference`` = (theta_d, theta_dot_d, theta_ddot_d), arrays (N, 3);
    t [s] and the position error pe [m] (N,): torques [Nm] into ``out`` (N, 3), status codes
    into ``status`` (N,). The batched objects' one loop."""
    th, thd, thdd, tau, pose = measured
    th_d, thd_d, thdd_d = reference
    for i in range(th.shape[0]):
        o0, o1, o2, code = call_law(
            law, cfg, st, i, t[i],
            ((th[i, 0], th[i, 1], th[i, 2]), (thd[i, 0], thd[i, 1], thd[i, 2]),
             (thdd[i, 0], thdd[i, 1], thdd[i, 2]), (tau[i, 0], tau[i, 1], tau[i, 2]),
             (pose[i, 0], pose[i, 1], pose[i, 2])),
            ((th_d[i, 0], th_d[i, 1], th_d[i, 2]), (thd_d[i, 0], thd_d[i, 1], thd_d[i, 2]),
             (thdd_d[i, 0], thdd_d[i, 1], thdd_d[i, 2])),
            pe[i],
        )  # fmt: skip
        out[i, 0], out[i, 1], out[i, 2] = o0, o1, o2
        status[i] = code
