"""A sim frame handed to a process on the same host through shared memory, not the link.

A `frame` reply carries 4.2 MB of panorama. Through Zenoh those bytes are copied into its buffers,
twice through the loopback socket and once out of `ZBytes`. Between two processes of one host the sim
instead renders the panorama straight into a slot of a file in /dev/shm; the reply carries its usual
map with a pointer to the slot, and the client copies the arrays out once (docs/PROTOCOL.md,
"Shared-memory frames"; docs/BENCHMARKS.md, "The fabric").

- A client names its host in every request (`shm_host`: `HOST`, which tells network namespaces and
  /dev/shm mounts apart, so a simulated host is another host). A reply to a request from the ring's
  own host whose arrays all lie in one of its slots is sent as a pointer (`SharedFrames.encode`); any
  other gets a frame of its own bytes, as before.
- The ring is one file of SLOTS slots. Each has a sequence number that is odd while the slot is
  rendered into (a seqlock): `read_tail` copies the arrays out and then checks that the number did not
  move, so a slot rendered into again meanwhile is `SharedFrameLost`, never torn pixels. Pointers are
  offered only for requests that may be asked again (a sim `frame` or `observe`), and `bus.request`
  then asks for the reply inline.
- The file is deleted when its ring is closed. A process that was killed leaves its file behind,
  unlocked: the next ring made on the host deletes such files (each ring holds a lock on its own).
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import logging
import mmap
import os
import re
import struct
import threading
import time
import uuid
from collections import OrderedDict
from collections.abc import Mapping
from typing import Any

import msgpack
import numpy as np

from tsnav.kernel import protocol

log = logging.getLogger("tsnav.kernel.shm")

SHM_DIR = "/dev/shm"
PREFIX = "tsnav-frames-"
MAGIC = b"tsnavshm"
LAYOUT_VERSION = 1
HEAD = struct.Struct("<8sIIQ")  # magic, layout version, slots, slot size
SEQ = struct.Struct("<Q")
DATA = 4096  # where the slots begin: the header and the slots' sequence numbers come before
# a slot is rendered into again after this many more panoramas of its worker, which keeps the last
# two (sim.core.FRAMES_KEPT): two more slots leave every frame it holds untouched
SLOTS = 4
SPARE = 1 << 20  # a slot's room beyond its first layout: a panorama with segmentation fits in it too
MAX_SLOT = 256 << 20  # as protocol.MAX_FRAME_BYTES
STALE_S = 60.0  # an unlocked file younger than this may be a ring being made: left alone
OPEN_MAPS = 16  # the rings a reader keeps mapped (one per sim worker it fetches from)
_NAME = re.compile(rf"^{PREFIX}[0-9a-f]{{32}}$")


class SharedFrameLost(Exception):
    """A pointer's arrays cannot be read: their ring is gone, unreadable, or the slot was rendered
    into again."""


def host_token() -> str | None:
    """This process's host as shared memory sees it: the boot, the network namespace (a simulated host
    is another host) and the /dev/shm mount; None where there is no usable /dev/shm."""
    try:
        with open("/proc/sys/kernel/random/boot_id") as f:
            boot = f.read().strip()
        net = os.stat("/proc/self/ns/net").st_ino
        shm = os.stat(SHM_DIR)
    except OSError:
        return None
    if not os.access(SHM_DIR, os.W_OK | os.X_OK):
        return None
    return f"{boot}:{net}:{shm.st_dev}"


HOST = host_token()
_barred: str | None = None  # why this process may not open the rings of its host, once it found out


def client_host() -> str | None:
    """The host this process names in a request (`shm_host`): HOST, or None once it found that the
    rings here refuse it (another user's files, mode 0600). Its frames then come inline at once,
    instead of as pointers it cannot follow and asks for again."""
    return HOST if _barred is None else None


def _bar(reason: str) -> None:
    global _barred
    if _barred is None:
        _barred = reason
        log.warning("%s: asking for sim frames inline from now on", reason)


class SharedFrames:
    """One sim worker's ring of frame slots in a file of /dev/shm, for one thread. The file appears
    with the first frame, sized for it; a larger frame makes a new file (the arrays of the old one stay
    valid as long as they are referenced)."""

    def __init__(self, slots: int = SLOTS):
        self.slots = slots
        self.name: str | None = None
        self.slot_size = 0
        self._map: mmap.mmap | None = None
        self._whole: np.ndarray | None = None  # the map as bytes; its address places an array in a slot
        self._next = 0
        self._seq = [0] * slots
        self.failed: str | None = None  # why no ring could be made (it is not tried again)

    def arrays(self, layout: Mapping[str, tuple[tuple[int, ...], Any]]) -> dict[str, np.ndarray] | None:
        """The next slot's arrays, by name (`layout`: each one's shape and dtype), to render into; None
        when /dev/shm has no room for the ring (the frame is then made in private memory)."""
        if self.failed is not None:
            return None
        places, end = protocol.lay_out(layout)
        if self._map is None or end > self.slot_size:
            try:
                self._make(end)
            except OSError as exc:
                self.failed = f"{SHM_DIR} has no room for a ring of {self.slots} slots of {end} bytes: {exc}"
                log.warning("frames are made in private memory from now on: %s", self.failed)
                return None
        k = self._next
        self._next = (k + 1) % self.slots
        self._seq[k] += 1  # odd: every pointer to this slot's last frame is void from now on
        SEQ.pack_into(self._map, HEAD.size + 8 * k, self._seq[k])
        return protocol.views(self._whole, places, DATA + k * self.slot_size)

    def encode(self, message: Mapping[str, Any], request: Mapping[str, Any]) -> bytes | None:
        """A message map as a frame, with the schema version added, whose arrays stay in this ring, with
        the pointer that finds them (`shm_tail`), for a client on this host (`request` names it) when all
        its arrays lie in one slot; None for any other (it is then encoded as usual)."""
        if self._whole is None or HOST is None or request.get("shm_host") != HOST:
            return None
        address = self._whole.ctypes.data + DATA
        slots: set[int] = set()
        extent = 0

        def default(obj: Any) -> Any:
            nonlocal extent
            if isinstance(obj, protocol.Packed):  # packed only for a frame that carries its bytes
                obj = obj.array
            if isinstance(obj, np.ndarray):
                if not obj.size:  # an empty array has no place: its reference may point anywhere
                    return protocol.array_ref(obj, 0)
                at = obj.ctypes.data - address
                k = at // self.slot_size
                at -= k * self.slot_size
                if (
                    not (0 <= k < self.slots and at + obj.nbytes <= self.slot_size)
                    or not obj.flags.c_contiguous
                ):
                    raise _NotShared
                slots.add(k)
                extent = max(extent, at + obj.nbytes)
                return protocol.array_ref(obj, at)
            if obj is _TAIL:  # packed last: every array has been placed by now
                if len(slots) != 1:  # no array with bytes, or arrays of two frames
                    raise _NotShared
                return self._pointer(next(iter(slots)), extent)
            if isinstance(obj, np.generic):
                return obj.item()
            raise _NotShared  # something protocol.encode refuses

        try:
            head = msgpack.packb(
                {"v": protocol.SCHEMA_VERSION, **message, "shm_tail": _TAIL},
                default=default,
                use_bin_type=True,
            )
        except _NotShared:
            return None
        return len(head).to_bytes(protocol.HEADER, "little") + head

    def _pointer(self, slot: int, size: int) -> dict[str, Any]:
        """Where a reply's `size` bytes of arrays lie in `slot`, sealed: its panorama is rendered by now."""
        if self._seq[slot] % 2:
            self._seq[slot] += 1
            SEQ.pack_into(self._map, HEAD.size + 8 * slot, self._seq[slot])
        return {"name": self.name, "slot": slot, "seq": self._seq[slot], "size": size}

    def _make(self, need: int) -> None:
        """A new file with slots of `need` bytes and SPARE, replacing any older one."""
        self.close()
        sweep()
        slot = min(MAX_SLOT, -(-(need + SPARE) // mmap.PAGESIZE) * mmap.PAGESIZE)
        name = PREFIX + uuid.uuid4().hex
        path = os.path.join(SHM_DIR, name)
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o600)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # held while the map lives: see sweep()
            size = DATA + self.slots * slot
            os.posix_fallocate(fd, 0, size)  # ENOSPC now, not SIGBUS on a write later
            ring = mmap.mmap(fd, size)  # keeps its own duplicate of fd, and so the lock
        except OSError:
            os.unlink(path)
            raise
        finally:
            os.close(fd)
        HEAD.pack_into(ring, 0, MAGIC, LAYOUT_VERSION, self.slots, slot)
        self._map, self.name, self.slot_size = ring, name, slot
        self._whole = np.frombuffer(ring, np.uint8)
        self._seq, self._next = [0] * self.slots, 0

    def close(self) -> None:
        """Deletes the ring's file: a pointer into it is SharedFrameLost from now on. Arrays still
        referenced keep their memory until they are dropped."""
        if self._map is None:
            return
        with contextlib.suppress(FileNotFoundError):
            os.unlink(os.path.join(SHM_DIR, self.name))
        self._whole = None
        with contextlib.suppress(BufferError):  # frames still held: the map goes with the last of them
            self._map.close()
        self._map = None


class _NotShared(Exception):
    """Raised inside msgpack's packing: the message cannot travel as a pointer."""


_TAIL = object()  # stands for the pointer in the map until the arrays before it are placed


def sweep() -> int:
    """Deletes the rings of processes that died without closing them (no lock held, older than
    STALE_S); returns how many."""
    gone, now = 0, time.time()
    try:
        entries = list(os.scandir(SHM_DIR))
    except OSError:
        return 0
    for entry in entries:
        if not _NAME.match(entry.name):
            continue
        try:
            fd = os.open(entry.path, os.O_RDONLY)
        except OSError:
            continue
        try:
            if now - os.fstat(fd).st_mtime < STALE_S:
                continue
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:  # locked: its ring's process lives
            continue
        finally:
            os.close(fd)  # also releases a lock we took
        try:
            os.unlink(entry.path)
            gone += 1
        except OSError:
            pass
    if gone:
        log.info("deleted %d shared-memory ring(s) of processes that are gone", gone)
    return gone


# name -> (map, its file's descriptor, slots, slot size): the descriptor tells when the file is gone
_maps: OrderedDict[str, tuple[mmap.mmap, int, int, int]] = OrderedDict()
_maps_lock = threading.Lock()


def _forget(name: str) -> None:
    ring, fd, _, _ = _maps.pop(name)
    ring.close()
    os.close(fd)


def _ring(name: str) -> tuple[mmap.mmap, int, int]:
    """A ring mapped for reading, kept among the last OPEN_MAPS. Opening one drops the maps of rings
    whose files are gone (a sim that closed or was swept): their memory is freed only when unmapped."""
    with _maps_lock:
        if name in _maps:
            _maps.move_to_end(name)
            ring, _, slots, slot_size = _maps[name]
            return ring, slots, slot_size
        for old in [n for n, (_, fd, _, _) in _maps.items() if os.fstat(fd).st_nlink == 0]:
            _forget(old)
        try:
            fd = os.open(os.path.join(SHM_DIR, name), os.O_RDONLY)
        except OSError as exc:
            if exc.errno in (errno.EACCES, errno.EPERM):  # not for a moment: every ring here is so
                _bar(
                    f"this process may not open the shared-memory rings of its host ({name}: {exc.strerror})"
                )
            raise SharedFrameLost(f"shared-memory ring {name} cannot be opened: {exc.strerror}") from exc
        try:
            size = os.fstat(fd).st_size
            if size < DATA:
                raise SharedFrameLost(f"shared-memory ring {name} has {size} bytes: not a tsnav ring")
            ring = mmap.mmap(fd, size, prot=mmap.PROT_READ)
            magic, version, slots, slot_size = HEAD.unpack_from(ring, 0)
            if magic != MAGIC or version != LAYOUT_VERSION or size < DATA + slots * slot_size:
                ring.close()
                raise SharedFrameLost(
                    f"shared-memory ring {name} is not a tsnav ring of layout {LAYOUT_VERSION}"
                )
        except BaseException:
            os.close(fd)
            raise
        _maps[name] = (ring, fd, slots, slot_size)
        while len(_maps) > OPEN_MAPS:
            _forget(next(iter(_maps)))
        return ring, slots, slot_size


def read_tail(pointer: Any) -> bytes:
    """The arrays a frame's `shm_tail` points at, copied out of their ring; SharedFrameLost when they
    cannot be read."""
    if not isinstance(pointer, dict):
        raise SharedFrameLost("the shared-memory pointer is not a map")
    name, slot, seq, size = (pointer.get(k) for k in ("name", "slot", "seq", "size"))
    if not (isinstance(name, str) and _NAME.match(name)):
        raise SharedFrameLost(f"{str(name)[:60]!r} names no tsnav shared-memory ring")
    if not all(type(v) is int for v in (slot, seq, size)):
        raise SharedFrameLost("the shared-memory pointer's slot, seq and size must be integers")
    ring, slots, slot_size = _ring(name)
    if not (0 <= slot < slots and 0 < size <= slot_size and seq % 2 == 0):
        raise SharedFrameLost(f"slot {slot} of {size} bytes (seq {seq}) lies outside ring {name}")
    where, at = HEAD.size + 8 * slot, DATA + slot * slot_size
    try:
        if SEQ.unpack_from(ring, where)[0] != seq:
            raise SharedFrameLost(f"slot {slot} of ring {name} was rendered into again before it was read")
        data = ring[at : at + size]
        if SEQ.unpack_from(ring, where)[0] != seq:
            raise SharedFrameLost(f"slot {slot} of ring {name} was rendered into again while it was read")
    except ValueError as exc:  # another thread closed the map (more than OPEN_MAPS rings in use)
        raise SharedFrameLost(f"ring {name} was closed while it was read") from exc
    return data
