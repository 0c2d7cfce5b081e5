"""Objects as plain data and back: what a checkpoint holds, and how minirt's own code rebuilds the rest.

A checkpoint is read with ``torch.load(weights_only=True)`` and torch's own allow-list, nothing added:
tensors, numbers, strings, ``None``, and lists, tuples and dicts of them. Such a file can name no
class to rebuild and no function to call. What a run keeps besides (numpy arrays and numbers, random
generators, deques, the objects inside an env) :func:`to_plain` writes as *marked* dicts of plain
data, and :func:`from_plain` rebuilds it with minirt's code alone:

- numpy arrays, numbers and dtypes of a plain dtype (numbers, booleans, text; never ``object``);
- numpy's random generators, from the fixed list :data:`BIT_GENERATORS`, their state set from the data;
- an object only *into* the object of the same class that minirt built itself from the run's config
  (``live``: the env made afresh for the resume), attribute by attribute; without one, only the
  classes of :data:`REBUILT_MODULES` (MiniGrid's world objects, which move between grid cells), made
  with ``cls.__new__`` and their attributes set;
- functions, classes and other fixed parts (a space's dtype, a vector env's env makers) are never
  stored: the live object's stay.

Every marked dict is checked as it is read: its kind, the dtype, that the bytes match the shape,
attribute names (no ``__dunder__``, no name of a method or property), how deep it nests. A file that
does not fit gets a ``ValueError`` naming where in it the fault lies.
"""

from __future__ import annotations

import collections
import enum
import functools
import inspect
import math
import numbers
import types

import numpy as np
import torch

#: The key that marks a dict as an encoded value, whose kind it holds; a dict of state may not use it.
MARK = "__plain__"
#: numpy's bit generators a stored generator may name.
BIT_GENERATORS = {g.__name__: g for g in (np.random.PCG64, np.random.PCG64DXSM, np.random.MT19937,
                                          np.random.Philox, np.random.SFC64)}
#: The modules whose classes :func:`from_plain` makes without a live object of the class to restore into.
REBUILT_MODULES = ("minigrid.core.world_object",)
#: The deepest nesting :func:`from_plain` reads (an env's state nests about ten deep).
MAX_DEPTH = 64
_DTYPE_KINDS = "biufcUS"  # bool, ints, floats, complex, text: no object, void or datetime


class _Absent:
    """No live value to restore into."""

    def __repr__(self) -> str:
        return "ABSENT"


ABSENT = _Absent()


def to_plain(value):
    """``value`` as plain data (see the module's docstring); tensors and plain data pass through."""
    if value is None or type(value) in (bool, int, float, str) or isinstance(value, torch.Tensor):
        return value  # exact types: numpy's float64 is a float, but pickles as numpy's
    if isinstance(value, np.ndarray):
        if value.dtype.kind not in _DTYPE_KINDS:
            raise TypeError(f"cannot store a numpy array of dtype {value.dtype} as plain data")
        return {MARK: "array", "dtype": value.dtype.str, "shape": list(value.shape), "data": _bytes(value)}
    if isinstance(value, np.generic):
        return {MARK: "scalar", "dtype": value.dtype.str, "data": _bytes(np.asarray(value))}
    if isinstance(value, np.dtype):
        return {MARK: "dtype", "dtype": value.str}
    if isinstance(value, np.random.Generator):
        return {MARK: "generator", "state": to_plain(value.bit_generator.state)}
    if isinstance(value, np.random.RandomState):
        return {MARK: "random_state", "state": to_plain(value.get_state(legacy=False))}
    if isinstance(value, collections.deque):
        return {MARK: "deque", "items": [to_plain(v) for v in value], "maxlen": value.maxlen}
    if isinstance(value, (set, frozenset)):
        return {MARK: type(value).__name__, "items": [to_plain(v) for v in value]}
    if type(value) is list:
        return [to_plain(v) for v in value]
    if type(value) is tuple:
        return tuple(to_plain(v) for v in value)
    if type(value) is collections.OrderedDict:  # a module's state dict: torch's allow-list has it, _metadata too
        out = collections.OrderedDict((k, to_plain(v)) for k, v in value.items())
        if hasattr(value, "_metadata"):
            out._metadata = value._metadata
        return out
    if type(value) is dict:
        if MARK in value:  # encoded already (an env snapshot inside a checkpoint's contents)
            return value
        bad = [k for k in value if not isinstance(k, (str, int, float, tuple, type(None)))]
        if bad:
            raise TypeError(f"cannot store a dict keyed by a {_name(type(bad[0]))} as plain data")
        return {k: to_plain(v) for k, v in value.items()}
    if isinstance(value, numbers.Number) or isinstance(value, _value_types()):  # made from the config, immutable
        return {MARK: "fixed", "what": _name(type(value)), "repr": repr(value)}
    if isinstance(value, enum.Enum):
        return {MARK: "enum", "class": _name(type(value)), "member": value.name}
    if callable(value) or isinstance(value, (types.MappingProxyType, types.ModuleType)):
        return {MARK: "fixed", "what": _name(type(value))}  # made with the object, from the config: not state
    if hasattr(value, "__dict__"):
        return {MARK: "object", "class": _name(type(value)),
                "attrs": {k: to_plain(v) for k, v in vars(value).items()}}
    raise TypeError(f"cannot store a {_name(type(value))} as plain data")


def from_plain(value, live=ABSENT, where: str = "the checkpoint", depth: int = 0):
    """Rebuild what :func:`to_plain` wrote; ``live``: the object of the same place in the run built afresh,
    which objects are restored into (in place) and whose fixed parts are kept."""
    if depth > MAX_DEPTH:
        raise ValueError(f"{where}: nested deeper than {MAX_DEPTH} levels")
    if value is None or isinstance(value, (bool, int, float, str, torch.Tensor)):
        return value
    if type(value) in (list, tuple):
        lives = live if type(live) is type(value) and len(live) == len(value) else [ABSENT] * len(value)
        return type(value)(from_plain(v, lv, f"{where}[{i}]", depth + 1) for i, (v, lv) in enumerate(zip(value, lives)))
    if type(value) not in (dict, collections.OrderedDict):
        raise ValueError(f"{where}: a {type(value).__name__}, not plain data")
    kind = value.get(MARK)
    if kind is None:
        return {k: from_plain(v, live.get(k, ABSENT) if type(live) is dict else ABSENT, f"{where}[{k!r}]", depth + 1)
                for k, v in value.items()}
    reader = _READERS.get(kind) if isinstance(kind, str) else None
    if reader is None:
        raise ValueError(f"{where}: {str(kind)[:40]!r} is no kind of stored value ({', '.join(_READERS)})")
    try:
        return reader(value, live, where, depth + 1)
    except (KeyError, TypeError, IndexError, AttributeError, OverflowError) as err:  # a field missing or of another type
        raise ValueError(f"{where}: a stored {kind} that does not fit ({type(err).__name__}: "
                         f"{str(err)[:120]})") from None


def check_like(value, template, where: str) -> None:
    """Refuse ``value`` (read from a file) unless it has the form of ``template`` (what this run builds):
    tensors of the same shape and dtype (any floating dtype for a floating one), arrays of the same shape and dtype, dicts with the same keys, lists and tuples of the same
    length (a list of the template's empty: any length), numbers where numbers are."""
    def fail(what):
        raise ValueError(f"{where}: {what}")

    if isinstance(template, torch.Tensor):  # a float's precision may differ (bf16 latches under autocast)
        if not isinstance(value, torch.Tensor) or value.shape != template.shape or (
                value.dtype != template.dtype and not (value.is_floating_point() and template.is_floating_point())):
            got = f"{tuple(value.shape)} {value.dtype}" if isinstance(value, torch.Tensor) else type(value).__name__
            fail(f"a tensor {tuple(template.shape)} {template.dtype} was expected; got {got}")
    elif isinstance(template, np.ndarray):
        if not isinstance(value, np.ndarray) or value.shape != template.shape or value.dtype != template.dtype:
            got = f"{value.shape} {value.dtype}" if isinstance(value, np.ndarray) else type(value).__name__
            fail(f"an array {template.shape} {template.dtype} was expected; got {got}")
    elif isinstance(template, dict):
        if not isinstance(value, dict) or set(value) != set(template):
            fail(f"a dict of {sorted(map(str, template))} was expected; got "
                 f"{sorted(map(str, value))[:8] if isinstance(value, dict) else type(value).__name__}")
        for k in template:
            check_like(value[k], template[k], f"{where}[{k!r}]")
    elif isinstance(template, (list, tuple)):
        if not isinstance(value, (list, tuple)) or (template and len(value) != len(template)):
            fail(f"a list of {len(template)} was expected; got {type(value).__name__}")
        for i, (v, t) in enumerate(zip(value, template)):
            check_like(v, t, f"{where}[{i}]")
    elif isinstance(template, bool):
        if not isinstance(value, bool):
            fail(f"True or False was expected; got {type(value).__name__}")
    elif isinstance(template, (int, float, np.integer, np.floating)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or (
                isinstance(template, (int, np.integer)) and not isinstance(value, int)):
            fail(f"a number was expected; got {type(value).__name__}")
        if isinstance(value, float) and not math.isfinite(value) and math.isfinite(template):
            fail(f"a finite number was expected; got {value}")


def check_tensors(value, where: str = "the checkpoint") -> None:
    """Refuse a tensor (anywhere in ``value``) that claims more elements than its storage holds: a view
    with stride 0 or overlapping strides over a small storage, which would grow into gigabytes when
    copied. Every tensor ``torch.save`` writes of a real one holds."""
    stack = [(value, where, 0)]
    while stack:
        item, at, depth = stack.pop()
        if depth > MAX_DEPTH:
            raise ValueError(f"{at}: nested deeper than {MAX_DEPTH} levels")
        if isinstance(item, torch.Tensor):
            if item.numel() * item.element_size() > item.untyped_storage().nbytes() or min(item.stride(), default=1) < 0:
                raise ValueError(f"{at}: a tensor of shape {tuple(item.shape)} over {item.untyped_storage().nbytes()} "
                                 "bytes of storage; no real tensor is stored so")
        elif isinstance(item, dict):
            stack.extend((v, f"{at}[{k!r}]", depth + 1) for k, v in item.items())
        elif isinstance(item, (list, tuple)):
            stack.extend((v, f"{at}[{i}]", depth + 1) for i, v in enumerate(item))


# ------------------------------------------------------------------ the readers of each kind
def _name(cls) -> str:
    return f"{cls.__module__}:{cls.__qualname__}"


def _bytes(array: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(np.frombuffer(np.ascontiguousarray(array).tobytes(), np.uint8).copy())


def _dtype(text, where) -> np.dtype:
    if not isinstance(text, str) or len(text) > 8:
        raise ValueError(f"{where}: {str(text)[:20]!r} is not a dtype")
    try:
        dtype = np.dtype(text)
    except TypeError:
        raise ValueError(f"{where}: {text!r} is not a dtype") from None
    if dtype.kind not in _DTYPE_KINDS or dtype.fields is not None or dtype.subdtype is not None:
        raise ValueError(f"{where}: dtype {text!r} is not one a checkpoint holds (numbers, booleans, text)")
    return dtype


def _data(value, nbytes: int, where) -> bytes:
    data = value["data"]
    if not isinstance(data, torch.Tensor) or data.dtype != torch.uint8 or data.dim() != 1 or data.numel() != nbytes:
        raise ValueError(f"{where}: {nbytes} bytes were expected")
    return data.numpy().tobytes()


def _array(value, live, where, depth):
    dtype = _dtype(value["dtype"], where)
    shape = value["shape"]
    if not (isinstance(shape, list) and len(shape) <= 32 and all(type(n) is int and n >= 0 for n in shape)):
        raise ValueError(f"{where}: {str(shape)[:40]} is not the shape of an array")
    return np.frombuffer(_data(value, math.prod(shape) * dtype.itemsize, where), dtype).reshape(shape).copy()


def _scalar(value, live, where, depth):
    dtype = _dtype(value["dtype"], where)
    return np.frombuffer(_data(value, dtype.itemsize, where), dtype)[0]


def _dtype_reader(value, live, where, depth):
    return _dtype(value["dtype"], where)


def _generator(value, live, where, depth):
    state = from_plain(value["state"], ABSENT, where, depth)
    name = state["bit_generator"] if isinstance(state, dict) else None
    if name not in BIT_GENERATORS:
        raise ValueError(f"{where}: {str(name)[:40]!r} is not one of numpy's bit generators {sorted(BIT_GENERATORS)}")
    gen = live if isinstance(live, np.random.Generator) and type(live.bit_generator).__name__ == name \
        else np.random.Generator(BIT_GENERATORS[name]())
    try:
        gen.bit_generator.state = state
    except (ValueError, TypeError, KeyError) as err:
        raise ValueError(f"{where}: not the state of a {name} generator ({str(err)[:80]})") from None
    return gen


def _random_state(value, live, where, depth):
    state = from_plain(value["state"], ABSENT, where, depth)
    rs = live if isinstance(live, np.random.RandomState) else np.random.RandomState()
    if not isinstance(state, dict) or state.get("bit_generator") != "MT19937":
        raise ValueError(f"{where}: not the state of a RandomState")
    try:
        rs.set_state(state)
    except (ValueError, TypeError, KeyError) as err:
        raise ValueError(f"{where}: not the state of a RandomState ({str(err)[:80]})") from None
    return rs


def _deque(value, live, where, depth):
    maxlen = value["maxlen"]
    if maxlen is not None and (type(maxlen) is not int or maxlen < 0):
        raise ValueError(f"{where}: maxlen {maxlen!r} is not a length")
    lives = list(live) if isinstance(live, collections.deque) and len(live) == len(value["items"]) else None
    return collections.deque(_items(value, lives, where, depth), maxlen=maxlen)


def _items(value, lives, where, depth) -> list:
    items = value["items"]
    if not isinstance(items, list):
        raise ValueError(f"{where}: its items are not a list")
    lives = lives or [ABSENT] * len(items)
    return [from_plain(v, lv, f"{where}[{i}]", depth) for i, (v, lv) in enumerate(zip(items, lives))]


def _set(value, live, where, depth):
    return set(_items(value, None, where, depth))


def _frozenset(value, live, where, depth):
    return frozenset(_items(value, None, where, depth))


def _enum(value, live, where, depth):
    if not isinstance(live, enum.Enum) or value["class"] != _name(type(live)):
        raise ValueError(f"{where}: a stored {str(value['class'])[:60]} where this run has "
                         f"{_name(type(live)) if live is not ABSENT else 'nothing'}")
    try:
        return type(live)[value["member"]]
    except KeyError:
        raise ValueError(f"{where}: {str(value['member'])[:40]!r} is no member of {type(live).__name__}") from None


def _value_types() -> tuple:
    """minirt's immutable values (a run's timing), kept as fixed parts: the live one, checked to be equal."""
    from .timing import RandomDelta, Timing

    return RandomDelta, Timing


def _fixed(value, live, where, depth):
    if live is ABSENT:
        raise ValueError(f"{where}: a fixed part ({str(value.get('what'))[:60]}) where this run has nothing")
    if "repr" in value and value["repr"] != repr(live):
        raise ValueError(f"{where}: {str(value['repr'])[:60]} was stored, this run has {repr(live)[:60]}")
    return live


def settable(name) -> bool:
    """Whether ``name`` may be set as an attribute from a checkpoint: an identifier, not a ``__dunder__``."""
    return isinstance(name, str) and name.isidentifier() and not name.startswith("__")


@functools.lru_cache(maxsize=None)
def _rebuilt_classes() -> dict:
    import importlib

    classes = {}
    for name in REBUILT_MODULES:
        try:
            module = importlib.import_module(name)
        except ImportError:  # an env family that is not installed has no objects to rebuild
            continue
        classes.update({_name(obj): obj for _, obj in inspect.getmembers(module, inspect.isclass)
                        if obj.__module__ == name})
    return classes


def _object(value, live, where, depth):
    name, attrs = value["class"], value["attrs"]
    if not isinstance(attrs, dict):
        raise ValueError(f"{where}: the attributes of a stored object are not a dict")
    if live is not ABSENT and live is not None and name == _name(type(live)):
        obj = live  # restored in place: the object minirt built for this run
    else:
        cls = _rebuilt_classes().get(name) if isinstance(name, str) else None
        if cls is None:
            here = _name(type(live)) if live is not ABSENT else "nothing"
            raise ValueError(f"{where}: a stored {str(name)[:60]} where this run has {here}")
        obj = cls.__new__(cls)
    for key, item in attrs.items():
        if not settable(key):
            raise ValueError(f"{where}: {str(key)[:40]!r} is not an attribute a checkpoint sets")
        static = inspect.getattr_static(type(obj), key, None)
        if callable(static) or hasattr(static, "__get__"):
            raise ValueError(f"{where}: {key!r} is a method or property of {type(obj).__name__}, not state")
        setattr(obj, key, from_plain(item, vars(obj).get(key, ABSENT), f"{where}.{key}", depth))
    return obj


_READERS = {"array": _array, "scalar": _scalar, "dtype": _dtype_reader, "generator": _generator,
            "random_state": _random_state, "deque": _deque, "set": _set, "frozenset": _frozenset,
            "enum": _enum, "fixed": _fixed, "object": _object}
