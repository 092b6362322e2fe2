"""The file :meth:`RewardGenerator.save` writes, and the schema :meth:`~.load` checks.

A saved generator is a NumPy ``.npz`` archive (a zip of ``.npy`` members; no pickle):
``meta.npy``, JSON text ``{"format": 2, "gamma_e", "integration", "sensors", "options"}``,
the config and the single source of every constant; and ``state_<field>.npy`` for every
field of :class:`~sgreward.core.state.GeneratorState` except the constants ``par`` and
``ipar`` (:data:`DERIVED`, built from the config by :func:`~sgreward.core.state.new_state`)
and the work space ``scratch`` (recreated).

:class:`SavedFile` trusts nothing in a file. It opens regular files only (``os.stat``
first; a FIFO is never opened), reads the zip directory's size from its end record before
the directory, and each member's size from the directory and its ``.npy`` header before
its data: a member larger than the config's shape for it (plus :data:`HEADER_ALLOWANCE`)
is refused unread, so a file costs at most the memory of the state it describes. Each
array must have the fresh state's dtype (byte-swapped arrays are converted to native
order, Fortran-ordered ones to C order) and shape, so fields added to ``GeneratorState``
are picked up. The values are then checked: every length within its capacity, every index
within its array (no kernel can read or write out of bounds), every float finite and in
range, booleans 0 or 1, ``glob``'s copies of the config's constants equal to the derived
ones. Files of format 1 (which also held ``par``, ``ipar`` and ``scratch``) are read if
their ``par`` and ``ipar`` equal the derived ones (``scratch`` is never read). Every
failure is a :class:`~sgreward.errors.SavedStateError` naming the file and the member.
"""

from __future__ import annotations

import dataclasses
import io
import json
import os
import stat
import struct
import sys
import zipfile
from dataclasses import dataclass
from typing import IO, Any

import numpy as np
from numpy.typing import NDArray

from sgreward._validation import config_error
from sgreward.core.integration import Integration
from sgreward.core.linear_solver import refresh_sums, sums_about
from sgreward.core.predictors import PredictorSpec
from sgreward.core.sensor import SensorSpec
from sgreward.core.state import GeneratorState, keeps_sums, scaled_history
from sgreward.errors import ConfigError, SavedStateError
from sgreward.registry import INTEGRATIONS, integration_class

__all__ = ["DERIVED", "FORMAT", "META", "OPTIONS", "SavedFile", "Settings", "encode"]

#: The format :func:`encode` writes; :class:`SavedFile` reads 1, 2 and 3.
FORMAT = 3
#: State fields that formats 1 and 2 did not have, rebuilt from the saved history.
ADDED_IN_3 = ("lin", "lin_age")
#: The member holding the config as JSON.
META = "meta.npy"
#: State fields built from the config, not saved (format 1 saved them; they must agree).
DERIVED = ("par", "ipar")
#: State fields never saved nor read (recreated).
NOT_SAVED = ("scratch",)
#: Keyword options of the generator recorded in the config.
OPTIONS = ("delta_update", "delta_scope")
#: Bytes a member may hold beyond its array's data: the ``.npy`` header (NumPy's: 128).
HEADER_ALLOWANCE = 4096
#: Largest config member (``meta.npy``, UTF-32 text): some thousand sensors.
META_LIMIT = 1 << 20
#: Most members of an archive, and the largest zip directory read.
MAX_MEMBERS = 256
MAX_DIRECTORY = 1 << 20

#: What reading a damaged archive or member can raise: zipfile, zlib and numpy's header
#: parser raise a dozen types (BadZipFile, zlib.error, EOFError, OverflowError,
#: tokenize.TokenError, SyntaxError, RecursionError...); each becomes a SavedStateError.
_READ_ERRORS = Exception
_SUFFIX, _NPY = ".npy", np.lib.format
_HEADERS = {(1, 0): _NPY.read_array_header_1_0, (2, 0): _NPY.read_array_header_2_0}


@dataclass(frozen=True)
class Settings:
    """A saved generator's config, validated.

    Attributes:
        specs: The sensors.
        integration: The integration.
        gamma_e: Eq. 12's discount rate.
        options: The generator's keyword options (:data:`OPTIONS`) the file records.
    """

    specs: tuple[SensorSpec, ...]
    integration: Integration
    gamma_e: float
    options: dict[str, str]


def encode(settings: Settings, state: GeneratorState) -> bytes:
    """The archive of ``settings`` (JSON, as :meth:`SavedFile.settings` reads it) and ``state``.

    ``state``'s fields are saved but for those derived from the config or the work space.

    Raises:
        ConfigError: If the integration is not registered (:mod:`sgreward.registry`).
    """
    skip = (*DERIVED, *NOT_SAVED)
    arrays = {f"state_{k}": v for k, v in state._asdict().items() if k not in skip}
    buffer = io.BytesIO()
    np.savez(buffer, meta=np.array(json.dumps(_meta(settings))), **arrays)
    return buffer.getvalue()


def _meta(settings: Settings) -> dict[str, object]:
    integration = settings.integration
    if type(integration) is not integration_class(getattr(integration, "name", None)):
        name = getattr(integration, "name", type(integration).__name__)
        raise config_error(
            "RewardGenerator.save", "integration", f"cannot save integration {name!r}"
        )
    return {
        "format": FORMAT,
        "gamma_e": settings.gamma_e,
        "integration": {"name": integration.name, **dataclasses.asdict(integration)},  # type: ignore[call-overload]
        "sensors": [dataclasses.asdict(spec) for spec in settings.specs],
        "options": dict(settings.options),
    }


def _open_regular(path: str) -> IO[bytes]:
    """``path`` opened for reading if it is a regular file (a FIFO is never opened)."""
    info = os.stat(path)
    if not stat.S_ISREG(info.st_mode):
        raise ValueError("not a regular file (a directory, FIFO or device?)")
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0))
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):  # replaced since the stat
            raise ValueError("not a regular file")
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def _check_directory(fh: IO[bytes]) -> None:
    """Refuse an archive whose zip directory is larger than a saved state's could be."""
    size = fh.seek(0, os.SEEK_END)
    tail_size = min(size, 22 + 0xFFFF)
    fh.seek(size - tail_size)
    tail = fh.read(tail_size)
    at = tail.rfind(b"PK\x05\x06")
    if at < 0 or len(tail) - at < 22:
        raise ValueError("not a zip archive (no end of central directory record)")
    entries, dir_size, dir_offset = struct.unpack("<xxxxxxxxxxHII", tail[at : at + 20])
    if entries == 0xFFFF or dir_offset == 0xFFFFFFFF:
        raise ValueError("a zip64 archive: far larger than a saved state")
    if entries > MAX_MEMBERS or dir_size > MAX_DIRECTORY:
        raise ValueError(f"{entries} members ({dir_size} bytes of directory); too many")
    fh.seek(0)


class SavedFile:
    """A saved generator file, open for checked reading (a context manager).

    Args:
        path: The file.

    Raises:
        SavedStateError: On entering, if the file is not a regular file or not a zip
            archive of at most :data:`MAX_MEMBERS` plain members.
    """

    def __init__(self, path: str | os.PathLike[str]):
        self.path = os.fspath(path)
        self.format = 0
        self._fh: IO[bytes] | None = None
        self._zip: zipfile.ZipFile | None = None
        self._members: dict[str, zipfile.ZipInfo] = {}

    def error(self, member: str | None, detail: str) -> SavedStateError:
        """The error for ``detail`` about ``member`` (or the whole file, for None)."""
        msg = f"not a saved generator ({detail})" if member is None else f"{member}: {detail}"
        return SavedStateError(f"{self.path}: {msg}", file=self.path, member=member, detail=detail)

    def __enter__(self) -> SavedFile:
        try:
            self._fh = _open_regular(self.path)
            _check_directory(self._fh)
            self._zip = zipfile.ZipFile(self._fh)
            infos = self._zip.infolist()
        except _READ_ERRORS as exc:
            self.close()
            raise self.error(None, _reason(exc)) from None
        for info in infos:
            name = info.filename
            methods = (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED)
            problem = ("appears twice" if name in self._members else "is encrypted"
                       if info.flag_bits & 0x1 else "is not a file" if info.is_dir()
                       else "has an unsupported compression method"
                       if info.compress_type not in methods else "")  # fmt: skip
            if problem:
                self.close()
                raise self.error(name, f"the member {problem}")
            self._members[name] = info
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Close the archive and the file."""
        for part in (self._zip, self._fh):
            if part is not None:
                part.close()
        self._zip = self._fh = None

    def _read(self, name: str, dtype: np.dtype[Any], shape: tuple[int, ...]) -> NDArray[Any]:
        """Member ``name`` as a fresh native C-ordered array of ``dtype`` and ``shape``.

        For :data:`META`, ``dtype`` is ``"U"``: text of any length up to the limit.
        """
        info = self._members.get(name)
        if info is None:
            raise self.error(name, "the member is missing")
        nbytes = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
        limit = nbytes + HEADER_ALLOWANCE if dtype.kind != "U" else META_LIMIT
        if info.file_size > limit:
            raise self.error(
                name, f"the member holds {info.file_size} bytes, more than its shape needs "
                f"({limit} with the header); refused unread",
            )  # fmt: skip
        assert self._zip is not None
        try:
            with self._zip.open(info) as fp:
                version = _NPY.read_magic(fp)
                header = _HEADERS.get(version)
                if header is None:
                    raise ValueError(f".npy format {version} is not one save() writes")
                got_shape, fortran, got = header(fp, max_header_size=HEADER_ALLOWANCE)
                if dtype.kind == "U" and got.kind == "U":  # text: any length up to the limit
                    dtype, nbytes = got.newbyteorder("="), got.itemsize
                if got.hasobject or got.newbyteorder("=") != dtype or got_shape != shape:
                    raise ValueError(f"{got.str} {got_shape}, expected {dtype.str} {shape}")
                if nbytes > limit:
                    raise ValueError(f"{nbytes} bytes of text, more than {limit}")
                data = fp.read(nbytes)
                if len(data) != nbytes:
                    raise ValueError(f"truncated: {len(data)} of {nbytes} bytes of data")
                if fp.read(1):
                    raise ValueError("bytes after the array's data")
                if dtype.kind == "U":  # decoded here: numpy accepts invalid code points
                    big = got.byteorder == ">" or (got.byteorder == "=" and sys.byteorder == "big")
                    return np.array(data.decode("utf-32-be" if big else "utf-32-le").rstrip("\0"))
        except _READ_ERRORS as exc:
            raise self.error(name, _reason(exc)) from None
        if dtype.kind == "b" and (np.frombuffer(data, np.uint8) > 1).any():
            raise self.error(name, "booleans must be stored as bytes 0 or 1")
        flat = np.frombuffer(data, dtype=got)
        array = flat.reshape(shape[::-1]).T if fortran else flat.reshape(shape)
        return np.array(array, dtype=dtype.newbyteorder("="), order="C", copy=True)

    def settings(self) -> Settings:
        """The config in :data:`META`, validated (sets :attr:`format`)."""
        text = self._read(META, np.dtype("U"), ())
        try:
            meta = json.loads(str(text[()]))
        except (ValueError, RecursionError) as exc:
            raise self.error(META, f"not JSON: {_reason(exc)}") from None
        try:
            return self._parse(meta)
        except ConfigError as exc:
            raise self.error(META, str(exc)) from None
        except (TypeError, ValueError, KeyError, AttributeError, RecursionError) as exc:
            raise self.error(META, _reason(exc)) from None

    def _parse(self, meta: object) -> Settings:
        if not isinstance(meta, dict):
            raise ValueError("the config must be a JSON object")
        known = {"format", "gamma_e", "integration", "sensors", "options"}
        if set(meta) - known or known - {"options"} - set(meta):
            raise ValueError(f"unknown keys or missing keys: {sorted(meta)}, expected {known}")
        fmt = meta["format"]
        if type(fmt) is not int or fmt not in (1, 2, FORMAT):
            raise ValueError(f"format {fmt!r} is not one this version reads (1, 2, {FORMAT})")
        self.format = fmt
        integ = meta["integration"]
        if not isinstance(integ, dict) or integ.get("name") not in INTEGRATIONS:
            raise ValueError(f"integration must name one of {sorted(INTEGRATIONS)}")
        params = {k: v for k, v in integ.items() if k != "name"}
        integration = INTEGRATIONS[integ["name"]](**params)
        sensors = meta["sensors"]
        if not isinstance(sensors, list) or not all(isinstance(s, dict) for s in sensors):
            raise ValueError("sensors must be a list of objects")
        if not all(isinstance(s.get("predictor", {}), dict) for s in sensors):
            raise ValueError("a sensor's predictor must be an object")
        specs = [SensorSpec(**{**s, "predictor": PredictorSpec(**s.get("predictor", {}))})
                 for s in sensors]  # fmt: skip
        options = meta.get("options", {})
        if not isinstance(options, dict) or not all(
            k in OPTIONS and isinstance(v, str) for k, v in options.items()
        ):
            raise ValueError(f"options must map some of {list(OPTIONS)} to strings")
        return Settings(tuple(specs), integration, meta["gamma_e"], dict(options))

    def state(self, template: GeneratorState, specs: tuple[SensorSpec, ...]) -> GeneratorState:
        """The saved state, checked against ``template`` (a fresh state of the config).

        Args:
            template: ``new_state`` of the config in :data:`META`: the expected dtypes
                and shapes, and the derived constants.
            specs: The config's sensors (for the value checks and the messages).
        """
        skip = DERIVED + NOT_SAVED + (ADDED_IN_3 if self.format < 3 else ())
        saved = {f"state_{f}{_SUFFIX}": f for f in template._fields if f not in skip}
        allowed = set(saved) | {META}
        if self.format == 1:
            allowed |= {f"state_{f}{_SUFFIX}" for f in (*DERIVED, *NOT_SAVED)}
        for name in set(self._members) - allowed:
            raise self.error(name, f"an unexpected member (format {self.format})")
        arrays: dict[str, NDArray[Any]] = {
            f: self._read(n, getattr(template, f).dtype, getattr(template, f).shape)
            for n, f in saved.items()
        }
        if self.format == 1:
            for field in DERIVED:
                name, like = f"state_{field}{_SUFFIX}", getattr(template, field)
                if field == "ipar":  # format 1 predates ipar's fit_on column (always history)
                    like = np.ascontiguousarray(like[:, :3])
                if not np.array_equal(self._read(name, like.dtype, like.shape), like):
                    raise self.error(name, "the saved constants disagree with the config's")
        if self.format < 3:  # the running sums, exactly from the saved history
            arrays.update(lin=template.lin.copy(), lin_age=template.lin_age.copy())
        try:
            _check_values(arrays, template, specs)
            state = template._replace(**arrays)
            if self.format < 3:
                rebuild_sums(state)
            else:
                _check_sums(state, specs)
        except _Bad as exc:
            raise self.error(f"state_{exc.field}{_SUFFIX}", exc.detail) from None
        return state


class _Bad(Exception):
    def __init__(self, field: str, detail: str):
        self.field, self.detail = field, detail


def _need(ok: object, field: str, detail: str) -> None:
    if not ok:  # "[i] (sensor 'x') ..." reads "field[i] (sensor 'x') ..."
        raise _Bad(field, field + detail if detail.startswith("[") else detail)


def _within(values: NDArray[np.float64], low: float, high: float) -> bool:
    return bool(((values >= low) & (values <= high)).all())


#: Fields whose values :func:`_check_values` checks; in another integer field only a fresh
#: state's values are accepted (a new index field needs its rule here first).
_RULED_NAMES = (
    "glob hist hist_len delta d slot cache_len cache_hist cache_scaled cache_coef cache_index "
    "cache_terms cache_b cache_next total inputs m_e active lin lin_age"
)
_RULED = frozenset(_RULED_NAMES.split())
#: ``glob``'s learned entry (``frozen``); every other entry is derived from the config.
_FROZEN = 1


def _check_values(a: dict[str, NDArray[Any]], fresh: GeneratorState, specs: Any) -> None:
    """Raise :class:`_Bad` for the first value no kernel may be given (see the module)."""
    for field, array in a.items():
        if array.dtype.kind == "f" and not np.isfinite(array).all():
            pos = [int(i) for i in np.argwhere(~np.isfinite(array))[0]]
            raise _Bad(field, f"{field}{pos} is {array[tuple(pos)]}; values must be finite")
        same = np.array_equal(array, getattr(fresh, field))
        _need(field in _RULED or array.dtype.kind not in "iu" or same, field,
              f"{field} differs from a fresh state's (and has no rule to check it)")  # fmt: skip
    glob, frozen = a["glob"], a["glob"][_FROZEN]
    derived = np.delete(glob, _FROZEN) == np.delete(fresh.glob, _FROZEN)
    _need(frozen in (0.0, 1.0) and derived.all(), "glob",
          f"glob {glob.tolist()} disagrees with the config's {fresh.glob.tolist()}")  # fmt: skip
    n_slots, hl, inputs = a["cache_len"].shape[1], a["hist_len"], a["inputs"]
    _need((inputs == inputs[0]).all() and inputs[0] >= 0, "inputs",
          f"inputs {inputs.tolist()} must be one count >= 0 for all sensors")  # fmt: skip
    histories = [s.predictor.history for s in specs]
    for i, (v, h) in enumerate(zip(hl, histories, strict=True)):
        _need(0 <= v <= h, "hist_len", f"[{i}] (sensor {specs[i].name!r}) is {v}, outside [0, {h}]")
    short = {int(v) for v, h in zip(hl, histories, strict=True) if v < h}  # not yet full
    full = [h for v, h in zip(hl, histories, strict=True) if v == h]
    _need(len(short) <= 1 and all(h <= min(short) for h in full) if short else True,
          "hist_len", f"{hl.tolist()} cannot all count the same inputs ({histories})")  # fmt: skip
    for i, spec in enumerate(specs):
        p, at = spec.predictor, f"[{i}] (sensor {spec.name!r})"
        low, high = spec.clip_bounds
        tol = 1e-9 * (high - low) + 1e-12 * max(abs(low), abs(high))
        lo, span = (spec.min, spec.span) if p.units == "range" else (0.0, 1.0)
        n, slot, count = int(hl[i]), int(a["slot"][i]), int(inputs[i])
        _need(_within(a["hist"][i, :n], low, high), "hist", f"{at}: outside [{low}, {high}]")
        delta, mean = a["delta"][i], a["total"][i] / count if count else 0.0
        _need(low - tol <= delta <= spec.max + tol, "delta", f"{at} is {delta}, out of range")
        _need(a["d"][i] >= 0, "d", f"{at} is {a['d'][i]}, below 0")
        _need(low - tol <= mean <= high + tol and (count or a["total"][i] == 0), "total",
              f"{at} is {a['total'][i]}, not a sum of {count} inputs in range")  # fmt: skip
        _need(0.0 <= a["m_e"][i] <= 1.0, "m_e", f"{at} is {a['m_e'][i]}, outside [0, 1]")
        _need(0 <= a["cache_next"][i] < n_slots, "cache_next", f"{at}: outside [0, {n_slots})")
        _need(-1 <= slot < n_slots, "slot", f"{at} is {slot}, outside [-1, {n_slots})")
        _need(slot < 0 or (p.kind != "last" and p.window < a["cache_len"][i, slot] <= n),
              "slot", f"{at} is {slot}, a slot without a fit")  # fmt: skip
        for k in range(n_slots):
            m, terms = int(a["cache_len"][i, k]), int(a["cache_terms"][i, k])
            where = f"{at} slot {k}"
            _need(m == 0 or (p.kind != "last" and p.window < m <= n), "cache_len",
                  f"{where} holds {m}; a fit is on ({p.window}, {n}] inputs")  # fmt: skip
            most = 0 if m == 0 else p.window if p.kind == "linear" else m - p.window
            _need(terms == most or (p.kind == "svr" and 0 <= terms <= most), "cache_terms",
                  f"{where} has {terms} terms, not in [0, {most}]")  # fmt: skip
            hist, scaled = a["cache_hist"][i, k, :m], a["cache_scaled"][i, k, :m]
            _need(_within(hist, low, high), "cache_hist", f"{where}: outside [{low}, {high}]")
            _need(np.array_equal(scaled, (hist - lo) / span), "cache_scaled",
                  f"{where} is not cache_hist scaled by ({lo}, {span})")  # fmt: skip
            index, coef = a["cache_index"][i, k, :terms], a["cache_coef"][i, k, :terms]
            gamma = a["cache_b"][i, k, 1]
            if p.kind != "svr" or m == 0:
                _need(m == 0 or gamma == 0.0, "cache_b", f"{where}: gamma {gamma} is not 0")
                continue
            _need((np.diff(index) > 0).all() and (index >= 0).all() and
                  (index < m - p.window).all(), "cache_index",
                  f"{where}: indices out of order or outside [0, {m - p.window})")  # fmt: skip
            _need((coef != 0).all() and (np.abs(coef) <= p.c * (1 + 1e-9)).all(), "cache_coef",
                  f"{where}: a dual coefficient 0 or beyond C = {p.c}")  # fmt: skip
            _need(gamma > 0 and (p.gamma == "scale" or gamma == p.gamma_code), "cache_b",
                  f"{where}: gamma {gamma} is not the config's")  # fmt: skip


def rebuild_sums(state: GeneratorState) -> None:
    """Recompute every sensor's running sums from its history (a state saved without them)."""
    for i, keeps in enumerate(keeps_sums(state)):
        if keeps:
            refresh_sums(scaled_history(state, i), int(state.ipar[i, 0]), state.lin[i])
        state.lin_age[i] = 0


def exact_sums(state: GeneratorState, i: int) -> tuple[NDArray[np.float64], float]:
    """Sensor ``i``'s running sums recomputed exactly about its saved centre, and their size.

    Returns:
        ``(sums, size)``: the row ``state.lin[i]`` should hold within rounding (zeros for a
        sensor that keeps none), and a scale for that rounding (``n (1 + max |c|)^2``).
    """
    exact = np.zeros(state.lin.shape[1])
    if not keeps_sums(state)[i]:
        return exact, 1.0
    scaled = scaled_history(state, i)
    ref = float(state.lin[i, 0])
    sums_about(scaled, ref, int(state.ipar[i, 0]), exact)
    peak = float(np.abs(scaled - ref).max()) if scaled.size else 0.0
    return exact, max(1.0, scaled.size) * (1.0 + peak) ** 2


def _check_sums(state: GeneratorState, specs: Any) -> None:
    """Raise :class:`_Bad` unless the running sums are the saved history's within rounding.

    A fit made from sums that are not its history's would be another fit: the sums must
    agree with the exact ones (:func:`exact_sums`, centred on the
    saved ``r``) to ``1e-9`` of the history's size.
    """
    for i, spec in enumerate(specs):
        at = f"[{i}] (sensor {spec.name!r})"
        age = int(state.lin_age[i])
        _need(age >= 0, "lin_age", f"{at} is {age}, below 0")
        exact, size = exact_sums(state, i)
        close = np.abs(state.lin[i] - exact) <= 1e-9 * size
        _need(close.all(), "lin", f"{at}: the running sums are not the history's")


def _reason(exc: BaseException) -> str:
    """One line for ``exc``: its type and message."""
    text = str(exc.strerror if isinstance(exc, OSError) and exc.strerror else exc)
    return f"{type(exc).__name__}: {' '.join(text.split())}"[:300].rstrip(": ")
