"""The global state of a closed system, and its canonical form.

A state is a tuple of vehicles, the vehicle at position ``i`` having address
``i + 1``.  A vehicle is a tuple (fields below, by index) of hashable values:

* ``ROLE`` its behavior (role) name; ``AUTO``/``MODE`` the automaton and its
  discrete mode; ``VARS`` the leader variables ``((name, value), ...)``;
* ``LDR`` the leader register; ``PEERS`` the peer table ``((chan, addr), ...)``;
* ``LATCH`` signals the automaton emitted that no thread took yet (a set);
* ``THREADS`` ``((behavior, state, frame), ...)``;
* ``SERV`` pending service requests ``((name, reply chan, args), ...)``;
* ``JOIN`` the join rule's pick (an address) once made; ``SERIAL`` names made.

Values are those of :mod:`picc.runtime.values` (``Chan``, ``Vid``, bools) and
``None`` for an empty slot.

Canonical form (:func:`canonical`): vehicles of one symmetry class are
ordered by a signature that ignores names and identities (vehicles tied on it
told apart by whom their leader register and join pick point at, and who
points at them), vehicle ids are permuted accordingly; fresh names are renamed ``Chan(0, k)`` by first
occurrence; threads, requests and peers are sorted; peer entries for names the
vehicle no longer holds are dropped.  Two states with the same canonical form
are equal up to renaming of fresh names and permutation of symmetric vehicles,
which no property can tell apart.
"""

from __future__ import annotations

import bisect
from collections.abc import Sequence
from typing import Any, Final

from picc.runtime.values import Chan, Vid

# imported classes and module containers as Final names: the compiled
# code reads them from C statics, not from the module's dictionary
_ChanT: Final = Chan
_VidT: Final = Vid

# (Final: the compiled modules inline them, picc/verify/_native)
ROLE: Final = 0
AUTO: Final = 1
MODE: Final = 2
VARS: Final = 3
LDR: Final = 4
PEERS: Final = 5
LATCH: Final = 6
THREADS: Final = 7
SERV: Final = 8
JOIN: Final = 9
SERIAL: Final = 10

Vehicle = tuple[Any, ...]
GState = tuple[Vehicle, ...]
# a thread as the compiled loops read it (its fields unboxed: no generic
# indexing of an object per field)
_Thread = tuple[str, int, tuple[Any, ...]]


def vkey(v: object) -> tuple[int, ...]:
    """A sort key for any value (None, bools, Vid, Chan never compare directly)."""
    if v is None:
        return (0,)
    if v is True or v is False:
        return (1, int(v))          # type: ignore[arg-type]
    if isinstance(v, Vid):
        return (2, v.addr)
    if isinstance(v, Chan):
        return (3, v.owner, v.serial)
    if isinstance(v, tuple):
        out: tuple[int, ...] = (4, len(v))
        for x in v:
            out += vkey(x)
        return out
    return (5, hash(v))


def _code(v: object) -> int:
    """A value as an int blind to names and vehicle ids (for ordering)."""
    if v is None:
        return -1
    if isinstance(v, bool):
        return int(v)
    if type(v) is _VidT:
        return 2
    return 3


def _ikey(v: object) -> int:
    """A value as an int after renaming (names are Chan(0, k))."""
    if v is None:
        return -1
    if isinstance(v, bool):
        return int(v)
    if isinstance(v, Vid):
        return 10 + v.addr
    if isinstance(v, Chan):
        return 1000 + v.serial
    return 999


def _abstract(v: object) -> Any:
    if isinstance(v, tuple) and type(v) is tuple:
        return tuple(_abstract(x) for x in v)
    return _code(v)


_AKEYS: Final[dict[tuple[Any, ...], tuple[Any, ...]]] = {}
_KEYS: Final[dict[tuple[Any, ...], tuple[Any, ...]]] = {}
_CACHE_MAX: Final = 1 << 20


def _thread_akey(t: tuple[Any, ...]) -> tuple[Any, ...]:
    k = _AKEYS.get(t)
    if k is None:
        if len(_AKEYS) > _CACHE_MAX:
            _AKEYS.clear()
        k = _AKEYS[t] = (t[0], t[1], tuple([_code(v) for v in t[2]]))
    return k


def _thread_key(t: tuple[Any, ...]) -> tuple[Any, ...]:
    k = _KEYS.get(t)
    if k is None:
        if len(_KEYS) > _CACHE_MAX:
            _KEYS.clear()
        k = _KEYS[t] = (t[0], t[1], tuple([_ikey(v) for v in t[2]]))
    return k


def _sorted_threads(veh: Vehicle) -> Sequence[tuple[Any, ...]]:
    """A vehicle's threads in their name-blind order (:func:`_thread_akey`, ties as they are)."""
    threads: tuple[Any, ...] = veh[THREADS]
    # (threads at distinct behavior states, in their order, are in that order
    # already: the key orders by behavior and state first)
    t: _Thread
    u: _Thread
    for k in range(1, len(threads)):
        t, u = threads[k - 1], threads[k]
        if t[0] == u[0]:
            if t[1] < u[1]:
                continue
        elif t[0] < u[0]:
            continue
        return sorted(threads, key=_thread_akey)
    return threads


def signature(veh: Vehicle, sthreads: Sequence[tuple[Any, ...]] | None = None
              ) -> tuple[Any, ...]:
    """A vehicle's state with names and ids blurred: the order within a symmetry
    class.  (``sthreads``: its :func:`_sorted_threads`, when known.)"""
    akeys = (tuple(sorted(_thread_akey(t) for t in veh[THREADS])) if sthreads is None
             else tuple([_thread_akey(t) for t in sthreads]))
    return (veh[ROLE], veh[AUTO] or "", veh[MODE] or "",
            tuple((n, _code(x)) for n, x in veh[VARS]), _code(veh[LDR]),
            veh[LATCH], akeys,
            tuple(sorted((s[0], _abstract(s[2])) for s in veh[SERV])),
            veh[JOIN] is None)


def _colours(keys: Sequence[Any]) -> list[int]:
    rank = {k: r for r, k in enumerate(sorted(set(keys)))}
    return [rank[k] for k in keys]


def _refine(state: GState, sigs: list[tuple[Any, ...]]) -> list[int]:
    """Vehicles' signatures refined by whom they point at — their leader
    register and their join rule's pick — and who points at them (colour
    refinement: only what a permutation of vehicles preserves is read), so that
    vehicles alike in themselves but placed differently are told apart."""
    n = len(state)

    def ref(v: Any) -> int:
        if type(v) is _VidT:
            return v.addr - 1 if 0 < v.addr <= n else -1
        if type(v) is int and 0 < v <= n:
            return v - 1
        return -1

    out_edges = [(ref(veh[LDR]), ref(veh[JOIN])) for veh in state]
    return _refine_colours(_colours(sigs), tuple(out_edges))


def _refine_colours(colours: list[int], out_edges: tuple[tuple[int, int], ...]) -> list[int]:
    n = len(out_edges)
    into: list[list[tuple[int, int]]] = [[] for _ in range(n)]
    for p, (ldr, join) in enumerate(out_edges):
        if ldr >= 0:
            into[ldr].append((0, p))
        if join >= 0:
            into[join].append((1, p))
    # (colours are dense ranks, 0 .. k - 1: the number of distinct ones is
    # the largest + 1)
    top = max(colours) if colours else -1
    for _ in range(n):
        if top == n - 1:
            break                      # every vehicle its own colour: nothing to split
        keys: list[tuple[Any, ...]] = []
        for p in range(n):
            ldr, join = out_edges[p]
            ins = into[p]
            if not ins:
                pointed: tuple[Any, ...] = ()
            elif len(ins) == 1:
                pointed = ((ins[0][0], colours[ins[0][1]]),)
            else:
                pointed = tuple(sorted([(kind, colours[q]) for kind, q in ins]))
            keys.append((colours[p], colours[ldr] if ldr >= 0 else -1,
                         colours[join] if join >= 0 else -1, pointed))
        # the keys' dense ranks, as _colours gives them (sorted once with
        # their positions, neighbours compared: no set or dictionary of them)
        ranked = sorted([(keys[p], p) for p in range(n)])
        new = [0] * n
        ntop = 0
        for j in range(1, n):
            if ranked[j][0] != ranked[j - 1][0]:
                ntop += 1
            new[ranked[j][1]] = ntop
        if n == 0:
            ntop = -1
        if ntop == top:
            break
        colours, top = new, ntop
    return colours


def canonical(state: GState, classes: Sequence[Sequence[int]] = (),
              moved: list[int] | None = None, ordered: bool = False) -> GState:
    """The canonical representative of ``state`` (see the module doc).

    ``classes`` are the symmetry classes: lists of vehicle positions that may
    be permuted (empty: no symmetry reduction).  With ``moved`` (positions),
    each entry is replaced by that vehicle's position in the result.  With
    ``ordered`` the threads keep their order (a schedule that runs them in
    creation order, :mod:`picc.verify.periodic`) and fields a vehicle has
    beyond ``SERIAL`` are kept.
    """
    n = len(state)
    order = list(range(n))
    ids: dict[int, int] | None = None
    if classes:
        sigs = [signature(v) for v in state]
        key: Sequence[Any] = sigs
        if any(len({sigs[p] for p in cls}) < len(cls) for cls in classes):
            key = _refine(state, sigs)
        for cls in classes:
            ranked = sorted(cls, key=lambda p: key[p])
            for slot, p in zip(cls, ranked):
                order[slot] = p
        if order != list(range(n)):
            ids = {order[new] + 1: new + 1 for new in range(n)}
            if moved is not None:
                moved[:] = [ids[p + 1] - 1 for p in moved]
    names: dict[Chan, Chan] = {}
    return tuple([_canon_vehicle(state[p], names, ids, ordered) for p in order])


def _canon_vehicle(veh: Vehicle, names: dict[Chan, Chan], ids: dict[int, int] | None,
                   ordered: bool = False, sthreads: Sequence[tuple[Any, ...]] | None = None
                   ) -> Vehicle:
    """One vehicle of the canonical form: its names renamed through ``names``
    (a name not in it yet gets the next number, in the order the vehicle is
    read), vehicle ids through ``ids``, threads, requests and peers sorted
    (``sthreads``: its :func:`_sorted_threads`, when known)."""

    ldr = _ren(veh[LDR], names, ids)
    vars_: tuple[Any, ...] = ()
    if veh[VARS]:
        vl = []
        ve: tuple[str, Any]                 # (unpacked natively)
        for ve in veh[VARS]:
            vl.append((ve[0], _ren(ve[1], names, ids)))
        vars_ = tuple(vl)
    threads = veh[THREADS]
    if sthreads is not None:
        threads = sthreads
    elif len(threads) > 1 and not ordered:
        threads = sorted(threads, key=_thread_akey)
    held: set[Chan] = set()
    track = bool(veh[PEERS])          # (held is read only to filter the peers)
    rthreads = []
    t: _Thread
    for t in threads:
        fr: tuple[Any, ...] = t[2]
        nf: list[Any] = []
        for v in fr:
            tv = type(v)
            if tv is _ChanT:
                if track:
                    held.add(v)
                m = names.get(v)
                if m is None:
                    m = names[v] = _ChanT(0, len(names))
                nf.append(m)
            elif tv is _VidT and ids is not None:
                addr = v[0]
                nf.append(_vid(ids.get(addr, addr)))
            else:
                nf.append(v)
        rthreads.append((t[0], t[1], tuple(nf)))
    if len(rthreads) > 1 and not ordered and _ties(rthreads):
        rthreads.sort(key=_thread_key)
    serv: tuple[Any, ...] = ()
    if veh[SERV]:
        for sv in veh[SERV]:
            if type(sv[1]) is _ChanT:
                held.add(sv[1])
            held.update(x for x in sv[2] if type(x) is _ChanT)
        serv = tuple(sorted((_ren(sv, names, ids) for sv in sorted(
            veh[SERV], key=lambda sv: (sv[0], _abstract(sv[2])))), key=vkey))
    peers: tuple[Any, ...] = ()
    if veh[PEERS]:
        pl = []
        pe: tuple[Any, int]                 # (unpacked natively)
        for pe in veh[PEERS]:
            c = pe[0]
            a = pe[1]
            if c in held:
                pl.append((names[c] if c in names else _ren(c, names, ids),
                           ids.get(a, a) if ids else a))
        pl.sort()
        peers = tuple(pl)
    join = veh[JOIN]
    if join is not None and ids:
        join = ids.get(join, join)
    if ordered:
        return (veh[ROLE], veh[AUTO], veh[MODE], vars_, ldr, peers, veh[LATCH],
                tuple(rthreads), serv, join, 0) + tuple(veh[SERIAL + 1:])
    return (veh[ROLE], veh[AUTO], veh[MODE], vars_, ldr, peers, veh[LATCH],
            tuple(rthreads), serv, join, 0)


def _ren(v: Any, names: dict[Chan, Chan], ids: dict[int, int] | None) -> Any:
    """A value renamed as :func:`_canon_vehicle` renames it: a name through
    ``names`` (the next number if it has none yet), an id through ``ids``."""
    t = type(v)
    if t is _ChanT:
        m = names.get(v)
        if m is None:
            m = names[v] = _ChanT(0, len(names))
        return m
    if t is _VidT and ids is not None:
        addr: int = v[0]
        return _vid(ids.get(addr, addr))
    if t is tuple:
        return tuple([_ren(x, names, ids) for x in v])
    return v


def _ties(threads: list[tuple[Any, ...]]) -> bool:
    """Whether two neighbours of ``threads``, in their name-blind order
    (:func:`_thread_akey`), are at the same behavior state.  If none are, the
    order by :func:`_thread_key` is the same: both order first by behavior
    and state, so sorting by it is needed only within such runs."""
    for k in range(1, len(threads)):
        if threads[k][1] == threads[k - 1][1] and threads[k][0] == threads[k - 1][0]:
            return True
    return False


def _ties_t(threads: tuple[Any, ...]) -> bool:
    """:func:`_ties` of a vehicle's stored threads."""
    t: _Thread
    u: _Thread
    for k in range(1, len(threads)):
        t, u = threads[k - 1], threads[k]
        if t[1] == u[1] and t[0] == u[0]:
            return True
    return False


def show_value(v: Any) -> str:
    if v is None:
        return "-"
    if v is True:
        return "True"
    if v is False:
        return "False"
    if isinstance(v, Vid):
        return f"V{v.addr}"
    if isinstance(v, Chan):
        return f"c{v.owner}.{v.serial}"
    return str(v)


def _walk_chans(v: Any, out: dict[Chan, None]) -> None:
    """The names in ``v`` in the order :func:`_canon_vehicle`'s renaming reads them."""
    t = type(v)
    if t is _ChanT:
        out.setdefault(v, None)
    elif t is tuple:
        for x in v:
            _walk_chans(x, out)


def _chans_in_order(veh: Vehicle, sthreads: Sequence[tuple[Any, ...]] | None = None
                    ) -> tuple[Chan, ...]:
    """The distinct names of a vehicle in the order its canonical form reads
    them (leader register, variables, frames of the threads in their
    name-blind order, pending requests): the order in which names new to the
    state are numbered.  (``sthreads``: its :func:`_sorted_threads`, when known.)"""
    seen: dict[Chan, None] = {}
    _walk_chans(veh[LDR], seen)
    for _, x in veh[VARS]:
        _walk_chans(x, seen)
    t: _Thread
    for t in _sorted_threads(veh) if sthreads is None else sthreads:
        fr: tuple[Any, ...] = t[2]
        for v in fr:
            if type(v) is _ChanT:
                seen.setdefault(v, None)
    if veh[SERV]:
        for sv in sorted(veh[SERV], key=lambda sv: (sv[0], _abstract(sv[2]))):
            _walk_chans(sv, seen)
    return tuple(seen)


_CHAN0: Final[list[Chan]] = []


def _chan0(k: int) -> Chan:
    """``Chan(0, k)``, one object per k (a NamedTuple's constructor is slow)."""
    while len(_CHAN0) <= k:
        _CHAN0.append(_ChanT(0, len(_CHAN0)))
    return _CHAN0[k]


_VID: Final[list[Vid]] = []


def _vid(addr: int) -> Vid:
    """``Vid(addr)``, one object per address (as :func:`_chan0`)."""
    while len(_VID) <= addr:
        _VID.append(_VidT(len(_VID)))
    return _VID[addr]


def _chan_code(c: Chan) -> int:
    """A name as one int (equal names, equal ints)."""
    return (c[0] << 40) | c[1]


def _target(v: Any) -> int | None:
    """The address a leader register or join pick points at (see :func:`_refine`)."""
    if type(v) is _VidT:
        return v.addr
    if type(v) is int:
        return v
    return None


class _Rank:
    """The number of an interned signature in the order of signatures
    (:meth:`Canon._sig_rank`), shared by the infos of its vehicles."""

    __slots__ = ("r",)

    def __init__(self, r: float) -> None:
        self.r = r


class _VInfo:
    """What the canonical form needs of one vehicle value, computed once."""

    __slots__ = ("at_low", "chans", "codes", "fixed", "join", "ldr", "okey", "outs", "outs0",
                 "sers", "sig", "srank", "sthreads", "veh")

    def __init__(self, veh: Vehicle, sig: tuple[Any, ...], okeys: dict[Any, int],
                 sthreads: Sequence[tuple[Any, ...]] | None = None,
                 nums: tuple[int, ...] | None = None) -> None:
        self.veh = veh
        self.sig = sig
        # its threads in their name-blind order (what canonicalising it reads)
        self.sthreads = _sorted_threads(veh) if sthreads is None else sthreads
        if nums is None:
            self.chans = _chans_in_order(veh, self.sthreads)
            # per name (in that order): a number for it, and its serial if it is
            # Chan(0, k) (renamed already), else -1 -- what the canonical forms'
            # numbering reads, as small ints
            self.codes = tuple([_chan_code(c) for c in self.chans])
            self.sers = tuple([c[1] if c[0] == 0 else -1 for c in self.chans])
        else:
            # its names are Chan(0, m) for these m, in reading order (known
            # to the caller): each its own code and serial
            self.chans = tuple([_chan0(m) for m in nums])
            self.codes = self.sers = nums
        self.ldr = _target(veh[LDR])
        self.join = _target(veh[JOIN])
        # a number for (signature, leader register's and join pick's targets):
        # all the vehicles' order reads of it
        ok = (id(sig), self.ldr, self.join)
        self.okey = okeys.setdefault(ok, len(okeys))
        # its signature's rank, once the vehicles' order has asked for it
        self.srank: _Rank | None = None
        # (numbers of its names, permutation or None) -> (interned vehicle, its id)
        self.outs: dict[tuple[Any, ...], tuple[Vehicle, int, _VInfo]] = {}
        # the same for no permutation, by the numbers alone
        self.outs0: dict[tuple[int, ...], tuple[Vehicle, int, _VInfo]] = {}
        # per number of names before it: whether the canonical form of this
        # (interned) vehicle is itself when the names below keep their numbers
        self.fixed: dict[int, bool] = {}
        # per number of names before it, when no name is numbered yet from
        # there on: what Canon.derive makes of it (:meth:`Canon._renumbered`)
        self.at_low: dict[int, _Renumbered] = {}


# What :meth:`Canon.derive` needs of a canonical state to canonicalise its
# successors: per vehicle its info, how many names the vehicles up to it hold
# (they hold names 0 .. n - 1), the key of the vehicles' order (None without
# symmetry), and whether the vehicle is its own canonical form there
# (:meth:`Canon._fixed`).  (Lists, never changed once made: derive copies
# them, and no tuple is made of them.)
Context = tuple[list["_VInfo"], list[int], tuple[int, ...] | None, list[bool]]


# Canon._renumbered: the interned canonical form of a vehicle whose names are
# numbered from ``low`` on, its id and info, how many names it numbered, whether
# each kept its own number, whether it is its own canonical form there, and the
# names it numbered (code, number)
_Renumbered = tuple[Vehicle, int, "_VInfo", int, bool, bool, tuple[tuple[int, int], ...]]


class Canon:
    """:func:`canonical` computed incrementally: the same result, each vehicle
    value's signature, names and canonical form remembered.

    A successor shares all but one or two vehicles with its (canonical)
    parent; each unchanged vehicle is found by identity, and its canonical form
    depends only on the numbers its names get and on the permutation, which
    recur.  Vehicles of canonical states are interned: equal vehicles are one
    object with a small integer id, and a state's key is the tuple of its
    vehicles' ids (cheap to hash and store).
    """

    _OUTS_MAX: Final = 256
    _VALUES_MAX: Final = 1 << 18
    _EPHEMERAL_MAX: Final = 1 << 14          # vehicle values not (yet) in a stored state

    def __init__(self, classes: Sequence[Sequence[int]] = ()) -> None:
        self.classes = [list(c) for c in classes]
        self.vehicles: list[Vehicle] = []              # id -> interned vehicle
        self._ids: dict[Vehicle, int] = {}             # interned vehicle -> id
        self._by_id: dict[int, _VInfo] = {}            # id(interned object) -> info
        self._by_value: dict[Vehicle, _VInfo] = {}     # other vehicle values -> info
        self._by_obj: dict[int, tuple[Vehicle, _VInfo]] = {}   # id(other vehicle object) -> it, info
        self._okeys: dict[tuple[Any, ...], int] = {}   # see _VInfo.okey (sigs are kept)
        self._sigs: dict[tuple[Any, ...], tuple[Any, ...]] = {}
        self._orders: dict[tuple[Any, ...], tuple[int, ...]] = {}
        # _sig_rank: the interned signatures sorted, and their numbers by id
        self._sig_sorted: list[tuple[Any, ...]] = []
        self._sig_ranks: dict[int, _Rank] = {}
        # _order_of: the order per signatures' colours (no class has a tie),
        # or per (colours, pointers)
        self._by_colours: dict[tuple[int, ...], tuple[int, ...]] = {}
        self._refined: dict[tuple[Any, ...], tuple[int, ...]] = {}
        self._ident: tuple[int, ...] = ()
        self.fallbacks = 0          # successors derive computed from scratch (tests count them)

    def intern(self, veh: Vehicle) -> tuple[Vehicle, int]:
        k = self._ids.get(veh)
        if k is None:
            k = self._ids[veh] = len(self.vehicles)
            self.vehicles.append(veh)
        else:
            veh = self.vehicles[k]
        return veh, k

    def _info(self, veh: Vehicle) -> _VInfo:
        oid: Any = id(veh)                   # (made an int object once)
        info = self._by_id.get(oid)
        if info is not None and info.veh is veh:
            return info
        hit = self._by_obj.get(oid)
        if hit is not None and hit[0] is veh:
            return hit[1]
        info = self._by_value.get(veh)
        if info is None:
            if len(self._by_value) > self._EPHEMERAL_MAX:
                self._by_value.clear()
            sthreads = _sorted_threads(veh)
            sig = signature(veh, sthreads) if self.classes else ()
            sig = self._sigs.setdefault(sig, sig)
            info = self._by_value[veh] = _VInfo(veh, sig, self._okeys, sthreads)
        if len(self._by_obj) > self._EPHEMERAL_MAX:
            self._by_obj.clear()
        self._by_obj[oid] = (veh, info)
        return info

    def _order(self, infos: list[_VInfo]) -> tuple[int, ...]:
        """The vehicles' order in the canonical form: a function of their
        (interned) signatures and of whom they point at, remembered."""
        mk = tuple([i.okey for i in infos])
        order = self._orders.get(mk)
        if order is None:
            if len(self._orders) > self._VALUES_MAX:
                self._orders.clear()
            order = self._orders[mk] = self._order_of(infos)
        return order

    def _sig_rank(self, sig: tuple[Any, ...]) -> float:
        """A number for an interned signature that orders signatures as they
        compare (kept as new ones come: between its neighbours' numbers,
        all renumbered when two come too close)."""
        return self._rank(sig).r

    def _rank(self, sig: tuple[Any, ...]) -> _Rank:
        """:meth:`_sig_rank`'s number, in an object the signature's infos
        share (renumbering sets it there)."""
        hit = self._sig_ranks.get(id(sig))
        if hit is not None:
            return hit
        srt = self._sig_sorted
        k = bisect.bisect_left(srt, sig)
        srt.insert(k, sig)
        ranks = self._sig_ranks
        lo = ranks[id(srt[k - 1])].r if k > 0 else None
        hi = ranks[id(srt[k + 1])].r if k + 1 < len(srt) else None
        out = ranks[id(sig)] = _Rank(0.0)
        if lo is None:
            out.r = 0.0 if hi is None else hi - 1.0
        elif hi is None:
            out.r = lo + 1.0
        else:
            r = (lo + hi) / 2
            if lo < r < hi:
                out.r = r
            else:
                for m, s in enumerate(srt):
                    ranks[id(s)].r = float(m)
        return out

    def _order_of(self, infos: list[_VInfo]) -> tuple[int, ...]:
        """The vehicles' order: each class sorted by signature, ties told apart
        by colour refinement (:func:`_refine_colours`).  Both read only the
        signatures' ranks among the vehicles (their colours) and, where a
        class has a tie, whom the vehicles point at: the order is remembered
        per colours, or per colours and pointers."""
        n = len(infos)
        nums = []
        for i in infos:
            sr = i.srank
            if sr is None:
                sr = i.srank = self._rank(i.sig)
            nums.append(sr.r)
        # each number's rank among the distinct ones (as _colours ranks them)
        uniq: list[float] = []
        for f in sorted(nums):
            if not uniq or f != uniq[-1]:
                uniq.append(f)
        cl: list[int] = []
        for f in nums:
            c = 0
            while uniq[c] != f:
                c += 1
            cl.append(c)
        colours = tuple(cl)
        hit = self._by_colours.get(colours)
        if hit is not None:
            return hit
        if len(uniq) < n and self._has_tie(cl):

            def ref(v: int | None) -> int:
                return v - 1 if v is not None and 0 < v <= n else -1

            edges = tuple([(ref(i.ldr), ref(i.join)) for i in infos])
            rk = (colours, edges)
            hit = self._refined.get(rk)
            if hit is None:
                if len(self._refined) > self._VALUES_MAX:
                    self._refined.clear()
                hit = self._refined[rk] = self._sorted_classes(
                    _refine_colours(list(colours), edges))
            return hit
        if len(self._by_colours) > self._VALUES_MAX:
            self._by_colours.clear()
        hit = self._by_colours[colours] = self._sorted_classes(colours)
        return hit

    def _has_tie(self, colours: list[int]) -> bool:
        """Whether two vehicles of a class have the same colour."""
        for cls in self.classes:
            for x in range(len(cls)):
                cx = colours[cls[x]]
                for y in range(x + 1, len(cls)):
                    if colours[cls[y]] == cx:
                        return True
        return False

    def _sorted_classes(self, key: Sequence[int]) -> tuple[int, ...]:
        """Each class's positions sorted by ``key`` (stably: ties keep their order)."""
        order = list(range(len(key)))
        for cls in self.classes:
            # (insertion sort: a class has a few vehicles)
            ranked: list[int] = []
            for p in cls:
                kp = key[p]
                j = len(ranked)
                ranked.append(p)
                while j > 0 and key[ranked[j - 1]] > kp:
                    ranked[j] = ranked[j - 1]
                    j -= 1
                ranked[j] = p
            for slot, p in zip(cls, ranked):
                order[slot] = p
        return tuple(order)

    def __call__(self, state: GState, moved: list[int] | None = None
                 ) -> tuple[tuple[int, ...], GState]:
        """(key, canonical form) of ``state``; ``moved`` as for :func:`canonical`."""
        key, out, _ = self.with_context(state, moved)
        return key, out

    def with_context(self, state: GState, moved: list[int] | None = None,
                     infos: list[_VInfo] | None = None
                     ) -> tuple[tuple[int, ...], GState, Context]:
        """(key, canonical form, its :data:`Context`) of ``state``, from scratch
        (``infos``: its vehicles' infos, when known)."""
        if infos is None:
            by_id = self._by_id
            infos = []
            for v in state:
                info = by_id.get(id(v))
                if info is None or info.veh is not v:
                    info = self._info(v)
                infos.append(info)
        n = len(state)
        ids: dict[int, int] | None = None
        perm: tuple[int, ...] | None = None
        order = self._order(infos) if self.classes else self._identity(n)
        if self.classes and order != self._identity(n):
            ids = {order[new] + 1: new + 1 for new in range(n)}
            perm = order
            if moved is not None:
                moved[:] = [ids[p + 1] - 1 for p in moved]
        names: dict[int, int] = {}
        key: list[int] = []
        out: list[Vehicle] = []
        tops: list[int] = []
        for p in order:
            info = infos[p]
            nums = []
            for c in info.codes:
                m = names.get(c)
                if m is None:
                    m = names[c] = len(names)
                nums.append(m)
            if perm is None:
                tn = tuple(nums)
                hit = info.outs0.get(tn)
                if hit is None:
                    hit = self._vehicle_out(info, nums, None, tn)
            else:
                ok = (tuple(nums), perm)
                hit = info.outs.get(ok)
                if hit is None:
                    hit = self._vehicle_out(info, nums, ids, ok)
            out.append(hit[0])
            key.append(hit[1])
            tops.append(len(names))
        res = tuple(out)
        return tuple(key), res, self._context(res, tops)

    def _context(self, out: GState, tops: list[int]) -> Context:
        by_id = self._by_id
        infos = [by_id[id(v)] for v in out]
        fixed = [self._fixed(info, tops[p - 1] if p else 0) for p, info in enumerate(infos)]
        if not self.classes:
            return infos, tops, None, fixed
        return infos, tops, tuple([i.okey for i in infos]), fixed

    def _fixed(self, info: _VInfo, low: int) -> bool:
        """Whether the interned vehicle of ``info``, placed after vehicles
        holding the names 0 .. low - 1, is its own canonical form: its other
        names come in its reading order as low, low + 1, ..., and renaming and
        sorting leave it as it is.  (Not always: two threads alike but for
        their names are read in their stored order, which the sort after the
        renaming may have changed.)"""
        hit = info.fixed.get(low)
        if hit is None:
            names: dict[int, int] = {}
            nums = []
            own = True               # every name gets its own number back
            for c, sr in zip(info.codes, info.sers):
                if 0 <= sr < low:
                    nums.append(sr)
                else:
                    m = names.setdefault(c, low + len(names))
                    nums.append(m)
                    if m != sr:
                        own = False
            if own:
                # renaming is the identity: the interned vehicle, a canonical
                # form already, comes out as it is (its threads, requests and
                # peers are in their sorted order, ties kept in place)
                hit = info.fixed[low] = True
                return hit
            tn = tuple(nums)
            out = info.outs0.get(tn)
            if out is None:
                out = self._vehicle_out(info, nums, None, tn)
            hit = info.fixed[low] = out[0] is info.veh
        return hit

    def derive(self, state: GState, parent: GState, pkey: tuple[int, ...], pctx: Context,
               moved: list[int] | None = None) -> tuple[tuple[int, ...], GState, Context]:
        """:meth:`with_context` of ``state``, a successor of the canonical
        state ``parent`` (key ``pkey``, context ``pctx``) that shares the
        parent's vehicle objects where they did not change.

        While the vehicles keep their order (the common case: a step rarely
        reorders a symmetry class), the vehicles before the first one that
        changed are the parent's, with the same names: the parent numbered its
        names in reading order, so those vehicles hold exactly the names
        0 .. tops[p - 1] - 1, each its own number.  From the first changed
        vehicle on, names are numbered as :meth:`with_context` would; once
        the numbering is the parent's again (every name so far its own
        number, as many names as the parent had there), the unchanged
        vehicles up to the next changed one are the parent's too."""
        n = len(state)
        changed = [p for p in range(n) if state[p] is not parent[p]]
        if not changed:
            return pkey, parent, pctx
        pinfos, ptops, pmk, pfixed = pctx
        infos = pinfos[:]
        for p in changed:
            infos[p] = self._info(state[p])      # (which looks the object up first)
        mk = None
        if pmk is not None:
            okeys = list(pmk)
            for p in changed:
                okeys[p] = infos[p].okey
            mk = tuple(okeys)
            order = self._orders.get(mk)
            if order is None:
                if len(self._orders) > self._VALUES_MAX:
                    self._orders.clear()
                order = self._orders[mk] = self._order_of(infos)
            if order != self._identity(n):
                self.fallbacks += 1
                return self.with_context(state, moved, infos)
        key = list(pkey)
        out = list(state)
        tops = ptops[:]
        fixed = pfixed[:]
        # the vehicles before the first changed one are the parent's if each
        # is its own canonical form
        p = 0
        first = changed[0]
        while p < first and pfixed[p]:
            p += 1
        count = low = ptops[p - 1] if p else 0   # names below `low` keep their numbers
        names: dict[int, int] = {}
        # names a vehicle taken from its memo numbered, not yet put in `names`
        pending: tuple[tuple[int, int], ...] | None = None
        same = True                      # every name numbered so far kept its number
        while p < n:
            if same and pfixed[p] and state[p] is parent[p] and count == ptops[p - 1]:
                # the numbering is the parent's and the vehicle its own
                # canonical form: it is the parent's
                if count != ptops[p]:
                    count = low = ptops[p]
                    names.clear()
                    pending = None
                p += 1
                continue
            info = infos[p]
            if not names and pending is None:
                # no name numbered since `low` (count == low, and the vehicles
                # before hold the names below it): what the vehicle becomes is
                # a function of it and of `low` alone, remembered
                memo = info.at_low.get(low)
                if memo is None:
                    memo = self._renumbered(info, low)
                vout, vkey, vinfo, nnew, kept, fx, pairs = memo
                out[p] = vout
                key[p] = vkey
                infos[p] = vinfo
                fixed[p] = fx
                count = low + nnew
                tops[p] = count
                if not kept:
                    same = False
                if pairs:
                    pending = pairs
                p += 1
                continue
            if pending is not None:
                names.update(pending)
                pending = None
            nums = []
            sers = info.sers
            for k, c in enumerate(info.codes):
                sr = sers[k]
                if 0 <= sr < low:
                    nums.append(sr)
                    continue
                m = names.get(c)
                if m is None:
                    m = names[c] = count
                    count += 1
                    if same and sr != m:
                        same = False
                nums.append(m)
            tn = tuple(nums)
            hit = info.outs0.get(tn)
            if hit is None:
                hit = self._vehicle_out(info, nums, None, tn)
            out[p], key[p], vinfo = hit
            infos[p] = vinfo
            before = tops[p - 1] if p else 0
            fxb = vinfo.fixed.get(before)
            fixed[p] = fxb if fxb is not None else self._fixed(vinfo, before)
            tops[p] = count
            p += 1
        return tuple(key), tuple(out), (infos, tops, mk, fixed)

    def _renumbered(self, info: _VInfo, low: int) -> _Renumbered:
        """What :meth:`derive` makes of a vehicle (``info``) whose names are
        numbered from ``low`` on with none numbered yet: its names below
        ``low`` keep their numbers, the others get ``low``, ``low + 1``, ...
        in reading order; remembered in ``info``."""
        names: dict[int, int] = {}
        count = low
        kept = True
        nums = []
        sers = info.sers
        for k, c in enumerate(info.codes):
            sr = sers[k]
            if 0 <= sr < low:
                nums.append(sr)
                continue
            m = names.get(c)
            if m is None:
                m = names[c] = count
                count += 1
                if sr != m:
                    kept = False
            nums.append(m)
        tn = tuple(nums)
        hit = info.outs0.get(tn)
        if hit is None:
            hit = self._vehicle_out(info, nums, None, tn)
        vinfo = hit[2]
        fx = vinfo.fixed.get(low)
        memo = info.at_low[low] = (hit[0], hit[1], vinfo, count - low, kept,
                                   fx if fx is not None else self._fixed(vinfo, low),
                                   tuple(names.items()))
        return memo

    def _identity(self, n: int) -> tuple[int, ...]:
        ident = self._ident
        if len(ident) != n:
            ident = self._ident = tuple(range(n))
        return ident

    def _vehicle_out(self, info: _VInfo, nums: list[int], ids: dict[int, int] | None,
                     ok: tuple[Any, ...]) -> tuple[Vehicle, int, _VInfo]:
        """The interned canonical form of ``info``'s vehicle with its names
        numbered ``nums`` and ids renamed by ``ids``, remembered in ``info``
        under ``ok`` (the numbers alone when ``ids`` is None)."""
        local = {c: _chan0(m) for c, m in zip(info.chans, nums)}
        v, k = self.intern(_canon_vehicle(info.veh, local, ids, sthreads=info.sthreads))
        vinfo = self._by_id.get(id(v))
        if vinfo is None:
            # with no requests and no two threads at one behavior state the
            # canonical form reads its names in the order this vehicle does:
            # they are Chan(0, m) for the numbers ``nums``
            known = None if v[SERV] or _ties_t(v[THREADS]) else tuple(nums)
            vinfo = self._by_id[id(v)] = self._info_for_interned(v, info.sig, known)
        outs = info.outs0 if ids is None else info.outs
        if len(outs) > self._OUTS_MAX:
            outs.clear()
        hit = outs[ok] = (v, k, vinfo)
        return hit

    def _info_for_interned(self, v: Vehicle, sig: tuple[Any, ...],
                           nums: tuple[int, ...] | None = None) -> _VInfo:
        """The info of a new interned vehicle, the canonical form of a vehicle
        whose (interned) signature is ``sig``: renaming names and ids and
        sorting leave a signature as it is.  (``nums``: its names' serials in
        reading order, when the caller knows them.)"""
        info = self._by_value.pop(v, None)
        if info is None:
            # a canonical vehicle's threads are sorted by _thread_key, which
            # orders them as _thread_akey does (ties broken by names and ids):
            # they are in their name-blind order already
            info = _VInfo(v, sig, self._okeys, v[THREADS], nums)
        info.veh = v
        return info
