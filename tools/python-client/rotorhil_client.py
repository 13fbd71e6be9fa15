"""A Python controller client for ``rotorhild`` over iceoryx2, protocol version 2 (see
``docs/protocol.md``).

The daemon publishes its rig's :class:`Manifest` once on ``rotorhil/<rig>/v2/manifest``
(history 1), then one :class:`SensorFrame` per plant step on ``rotorhil/<rig>/v2/sensors`` and
notifies ``rotorhil/<rig>/v2/sensors-ready``; a controller answers every frame with one
:class:`CommandFrame` on ``rotorhil/<rig>/v2/commands`` (``answers_step`` = the frame's
``step``, one current per manifest axis) and notifies ``rotorhil/<rig>/v2/commands-ready``. This
module is the Python counterpart of the Rust ``rotorhil_client::ControllerClient``:

- the frames and the manifest as ``ctypes.Structure`` types whose layout is the Rust
  ``#[repr(C)]`` layout of ``plugins/protocol/src/v2.rs`` and whose ``type_name()`` is the
  Rust ``#[type_name]`` (iceoryx2 refuses to connect ports whose payload type names, sizes or
  alignments differ);
- :class:`ControllerClient`, which opens the services with the daemon's settings, reads the
  manifest (:meth:`ControllerClient.manifest`), waits for the next frame by a wait mode
  (:func:`parse_wait`: ``block`` on the event listener, ``spin`` polling, or ``hybrid``, spin
  then block, the default), checks each frame's version and manifest id, and sends commands;
- :func:`run_controller`, the loop every controller needs: answer each frame once, in step
  order, and stop on the daemon's ``STATUS_FINAL`` frame.

It needs the iceoryx2 wheel of exactly the daemon's version, ``pip install iceoryx2==0.10.0``
(iceoryx2 versions do not interoperate). Example::

    import rotorhil_client as rh

    with rh.ControllerClient(rig="rk4", prefix="rotorhil") as client:
        m = client.manifest()
        sensor_of = [a.sensor for a in m.axes()]  # each axis's position sensor
        stats = rh.run_controller(
            client, lambda f: [-7000.0 * f.sensor_m[s] for s in sensor_of]
        )

Units are SI (m, A, rad/s, ns); the currents are the AMB's *control* currents I_c (the coils
carry I_b ± I_c), limited to ±``AxisChannel.current_limit_a`` (the manifest's).
"""

from __future__ import annotations

import ctypes
import dataclasses
import os
import struct
import sys
import time
from typing import Sequence, Callable, Optional, Tuple

import iceoryx2 as iox2

#: The iceoryx2 version the daemon is built with (``iceoryx2 = "=0.10.0"``).
ICEORYX2_VERSION = "0.10.0"

#: Version of the frames and the manifest; a frame of another version raises
#: :class:`ProtocolVersionError` ("protocol version N, this client speaks 2").
PROTOCOL_VERSION = 2
#: Sensor channels and current axes a frame can carry; bytes of a name.
MAX_SENSORS = 16
MAX_AXES = 8
NAME_LEN = 24
#: ``SensorChannel.axis`` / ``AxisChannel.sensor``: no link.
NO_INDEX = 0xFF

#: ``SensorFrame.status`` bit: the AMB is powered (bias and control current).
STATUS_AMB_ENABLED = 1 << 0
#: ``SensorFrame.status`` bit: the rotor touches the touchdown bearing.
STATUS_IN_CONTACT = 1 << 1
#: ``SensorFrame.status`` bit: the daemon's last frame of the run; a controller may exit. It is
#: not a sample (``step`` is the run's step count, the measurements are zero): never answer it.
STATUS_FINAL = 1 << 2
#: ``SensorFrame.status`` bit: a lockstep run (the daemon waits for every answer): answer every
#: frame in order. Without it (real time) a controller that falls behind answers the newest.
STATUS_LOCKSTEP = 1 << 3

#: Subscriber buffer of both publish-subscribe services (the daemon's ``BUFFER``).
SUBSCRIBER_BUFFER = 16
#: History of both publish-subscribe services.
HISTORY = 0

#: Default iceoryx2 ``global.prefix`` of ``rotorhild`` (``--iceoryx2-prefix``).
DEFAULT_PREFIX = "rotorhil"
#: Name of the built-in rig (``rig.name``).
DEFAULT_RIG = "rk4"


class SensorFrame(ctypes.Structure):
    """What the daemon publishes at every step (312 bytes, ``rotorhil::SensorFrame::v2``):
    ``sensor_count`` entries of ``sensor_m``/``sensor_code`` and ``axis_count`` of
    ``coil_current_a`` are in use, in the order of the :class:`Manifest` whose id is
    ``manifest_id``."""

    _fields_ = [
        ("version", ctypes.c_uint16),
        ("status", ctypes.c_uint16),
        ("run_id", ctypes.c_uint32),  # random, nonzero, new at every daemon start
        ("step", ctypes.c_uint64),
        ("sim_time_ns", ctypes.c_uint64),
        ("publish_monotonic_ns", ctypes.c_uint64),
        ("sensor_count", ctypes.c_uint8),
        ("axis_count", ctypes.c_uint8),
        ("reserved", ctypes.c_uint16),
        ("manifest_id", ctypes.c_uint32),
        ("speed_rad_per_s", ctypes.c_double),
        ("rotor_angle_rad", ctypes.c_double),
        ("sensor_m", ctypes.c_double * MAX_SENSORS),
        ("sensor_code", ctypes.c_int32 * MAX_SENSORS),
        ("coil_current_a", ctypes.c_double * MAX_AXES),
    ]

    @staticmethod
    def type_name() -> str:
        """The iceoryx2 payload type name; must equal the Rust ``#[type_name]``."""
        return "rotorhil::SensorFrame::v2"

    def sensors_m(self) -> list:
        """The displacements in use (m), manifest order."""
        return list(self.sensor_m[: min(self.sensor_count, MAX_SENSORS)])

    def __repr__(self) -> str:
        fields = ", ".join(f"{name}={getattr(self, name)!r}" for name, _ in self._fields_)
        return f"SensorFrame({fields})"


class CommandFrame(ctypes.Structure):
    """What a controller sends back (88 bytes, ``rotorhil::CommandFrame::v2``)."""

    _fields_ = [
        ("version", ctypes.c_uint16),
        ("axis_count", ctypes.c_uint8),  # must equal the manifest's
        ("reserved", ctypes.c_uint8 * 5),
        ("answers_step", ctypes.c_uint64),
        ("send_monotonic_ns", ctypes.c_uint64),
        ("current_a", ctypes.c_double * MAX_AXES),
    ]

    @staticmethod
    def type_name() -> str:
        """The iceoryx2 payload type name; must equal the Rust ``#[type_name]``."""
        return "rotorhil::CommandFrame::v2"

    @classmethod
    def new(
        cls,
        answers_step: int,
        currents_a: Sequence[float],
        send_monotonic_ns: Optional[int] = None,
    ) -> "CommandFrame":
        """A command of this protocol version for the axes in ``currents_a`` (at most
        ``MAX_AXES``), stamped with ``CLOCK_MONOTONIC`` by default."""
        if send_monotonic_ns is None:
            send_monotonic_ns = time.monotonic_ns()
        if len(currents_a) > MAX_AXES:
            raise ValueError(f"{len(currents_a)} currents: a frame carries at most {MAX_AXES}")
        padded = list(currents_a) + [0.0] * (MAX_AXES - len(currents_a))
        return cls(
            version=PROTOCOL_VERSION,
            axis_count=len(currents_a),
            answers_step=answers_step,
            send_monotonic_ns=send_monotonic_ns,
            current_a=(ctypes.c_double * MAX_AXES)(*padded),
        )


class SensorChannel(ctypes.Structure):
    """One sensor channel of the manifest (64 bytes)."""

    _fields_ = [
        ("name_bytes", ctypes.c_char * NAME_LEN),
        ("station", ctypes.c_uint16),
        ("kind", ctypes.c_uint8),
        ("adc_bits", ctypes.c_uint8),
        ("axis", ctypes.c_uint8),  # the axis it is the position sensor of, or NO_INDEX
        ("reserved", ctypes.c_uint8 * 11),
        ("angle_rad", ctypes.c_double),
        ("metres_per_code", ctypes.c_double),
        ("range_m", ctypes.c_double),
    ]

    @property
    def name(self) -> str:
        return self.name_bytes.decode("utf-8", "replace")


class AxisChannel(ctypes.Structure):
    """One current axis of the manifest (48 bytes)."""

    _fields_ = [
        ("name_bytes", ctypes.c_char * NAME_LEN),
        ("station", ctypes.c_uint16),
        ("kind", ctypes.c_uint8),
        ("bearing", ctypes.c_uint8),
        ("sensor", ctypes.c_uint8),  # its position sensor, or NO_INDEX
        ("reserved", ctypes.c_uint8 * 3),
        ("angle_rad", ctypes.c_double),
        ("current_limit_a", ctypes.c_double),  # the largest |current| the daemon accepts
    ]

    @property
    def name(self) -> str:
        return self.name_bytes.decode("utf-8", "replace")


class Manifest(ctypes.Structure):
    """What the channels of a run's frames are (1 448 bytes, ``rotorhil::Manifest::v2``),
    published by the daemon once per run on ``rotorhil/<rig>/v2/manifest``."""

    _fields_ = [
        ("version", ctypes.c_uint16),
        ("sensor_count", ctypes.c_uint8),
        ("axis_count", ctypes.c_uint8),
        ("id", ctypes.c_uint32),
        ("step_ns", ctypes.c_uint64),
        ("rig_name_bytes", ctypes.c_char * NAME_LEN),
        ("sensor_table", SensorChannel * MAX_SENSORS),
        ("axis_table", AxisChannel * MAX_AXES),
    ]

    @staticmethod
    def type_name() -> str:
        """The iceoryx2 payload type name; must equal the Rust ``#[type_name]``."""
        return "rotorhil::Manifest::v2"

    @property
    def rig_name(self) -> str:
        return self.rig_name_bytes.decode("utf-8", "replace")

    def sensors(self) -> list:
        """The sensor channels in use."""
        return list(self.sensor_table[: min(self.sensor_count, MAX_SENSORS)])

    def axes(self) -> list:
        """The current axes in use."""
        return list(self.axis_table[: min(self.axis_count, MAX_AXES)])


def _check_layout() -> None:
    """The sizes and offsets of the protocol tables (those of the Rust types and the generated C
    header, plugins/protocol/include/rotorhil_protocol.h)."""
    sizes = {SensorFrame: 312, CommandFrame: 88, SensorChannel: 64, AxisChannel: 48, Manifest: 1448}
    for ty, size in sizes.items():
        assert ctypes.sizeof(ty) == size and ctypes.alignment(ty) == 8, ty.__name__
    offsets = {
        (SensorFrame, "run_id"): 4,
        (SensorFrame, "step"): 8,
        (SensorFrame, "sensor_count"): 32,
        (SensorFrame, "manifest_id"): 36,
        (SensorFrame, "speed_rad_per_s"): 40,
        (SensorFrame, "sensor_m"): 56,
        (SensorFrame, "sensor_code"): 184,
        (SensorFrame, "coil_current_a"): 248,
        (CommandFrame, "axis_count"): 2,
        (CommandFrame, "answers_step"): 8,
        (CommandFrame, "send_monotonic_ns"): 16,
        (CommandFrame, "current_a"): 24,
        (SensorChannel, "station"): 24,
        (SensorChannel, "axis"): 28,
        (SensorChannel, "angle_rad"): 40,
        (AxisChannel, "sensor"): 28,
        (AxisChannel, "angle_rad"): 32,
        (Manifest, "step_ns"): 8,
        (Manifest, "sensor_table"): 40,
        (Manifest, "axis_table"): 40 + 64 * MAX_SENSORS,
    }
    for (ty, field), offset in offsets.items():
        assert getattr(ty, field).offset == offset, (ty.__name__, field)


_check_layout()

#: ``CommandFrame`` as ``struct`` packs it (native byte order, no padding: the ``#[repr(C)]``
#: layout above; the 5 pad bytes are the zeroed ``reserved``): what :meth:`ControllerClient.send`
#: writes straight into the loaned shared-memory sample, without a ``ctypes`` object per frame.
_COMMAND_STRUCT = struct.Struct("=HB5xQQ8d")
assert _COMMAND_STRUCT.size == ctypes.sizeof(CommandFrame)

#: The ``iceoryx2`` calls of the per-frame path, unbound (the wheel's Python wrappers
#: ``send_copy`` and ``Sample.payload`` cost about 1.5 and 2 µs a frame in asserts, casts and
#: ``POINTER`` objects; the underlying calls are what they wrap).
#: (``__loan_uninit`` and ``__assume_init`` are the wheel's own names for them in 0.10.0; the
#: public wrappers stand in should a wheel lack them.)
_assume_init = getattr(iox2.SampleMutUninit, "__assume_init", iox2.SampleMutUninit.assume_init)
_sample_mut_send = iox2.SampleMut.send


class ClientError(RuntimeError):
    """Opening the services, receiving or sending failed."""


class ProtocolVersionError(ClientError):
    """A frame or manifest of another protocol version: this client cannot read it."""

    def __init__(self, theirs: int) -> None:
        super().__init__(f"protocol version {theirs}, this client speaks {PROTOCOL_VERSION}")
        self.theirs = theirs


#: The spin budget of ``hybrid`` without a number (ns): ``WaitMode::DEFAULT_SPIN_NS`` of
#: ``plugins/protocol/src/wait.rs``.
DEFAULT_SPIN_NS = 200_000
#: The largest ``hybrid:<N>us`` budget (µs): ``WaitMode::MAX_SPIN_US``.
MAX_SPIN_US = 1_000_000
#: How long a hybrid wait polls flat out before it yields between polls (ns):
#: ``YIELD_AFTER_NS`` of ``plugins/protocol/src/wait.rs``.
YIELD_AFTER_NS = 5_000
#: The specs :func:`parse_wait` takes.
WAIT_SYNTAX = "block, spin, hybrid or hybrid:<N>us"


@dataclasses.dataclass(frozen=True)
class Wait:
    """How :meth:`ControllerClient.next_frame` waits: ``mode`` is ``"block"`` (on the
    ``sensors-ready`` listener at once), ``"spin"`` (poll, never block: a busy core) or
    ``"hybrid"`` (poll for ``spin_ns``, then block). See ``docs/protocol.md``, "Waiting"."""

    mode: str
    spin_ns: int = 0

    def phase_at(self, waited_ns: int) -> str:
        """What a wait that has gone on for ``waited_ns`` does before its next poll: ``"spin"``,
        ``"yield"`` or ``"block"`` (``WaitMode::phase_at``: hybrid spins for
        :data:`YIELD_AFTER_NS`, then yields between polls until its budget, then blocks)."""
        if self.mode != "hybrid":
            return self.mode
        if waited_ns >= self.spin_ns:
            return "block"
        return "spin" if waited_ns < YIELD_AFTER_NS else "yield"

    def between(self, after_lockstep_frame: bool) -> "Wait":
        """The mode to wait by for the next frame (``WaitMode::between``): this one after a
        lockstep frame; after a real-time frame (one every step period) or before the first,
        ``hybrid`` blocks at once."""
        if self.mode == "hybrid" and not after_lockstep_frame:
            return Wait("block")
        return self

    def spins_at(self, waited_ns: int) -> bool:
        """Whether a wait that has gone on for ``waited_ns`` still polls without blocking."""
        return self.phase_at(waited_ns) != "block"

    def __str__(self) -> str:
        return f"hybrid:{self.spin_ns // 1000}us" if self.mode == "hybrid" else self.mode


def parse_wait(spec: str) -> Wait:
    """Parses a wait spec exactly as ``WaitMode::parse`` of ``plugins/protocol/src/wait.rs``
    does (the one parser of the daemon, ``rotorhil-ctrl`` and the C client; a test checks
    that this one agrees): ``block``, ``spin``, ``hybrid`` (the default budget) or
    ``hybrid:<N>us`` (N whole µs from 1 to :data:`MAX_SPIN_US`), case-insensitive, blanks
    around the parts allowed. Raises :class:`ValueError` naming the spec."""
    head = f"wait mode {_rust_debug(spec)}: "
    s = spec.strip(_RUST_WHITESPACE)
    low = s.lower() if s.isascii() else None
    if low in ("block", "spin"):
        return Wait(low)
    if low == "hybrid":
        return Wait("hybrid", DEFAULT_SPIN_NS)
    if not (s[:7].isascii() and s[:7].lower() == "hybrid:"):
        raise ValueError(head + "expected " + WAIT_SYNTAX)
    budget = s[7:].strip(_RUST_WHITESPACE)
    if budget[-2:].isascii() and budget[-2:].lower() == "us" and len(budget) >= 2:
        number = budget[:-2]
    elif budget.endswith("µs"):
        number = budget[: -len("µs")]
    else:
        raise ValueError(head + "the spin budget is in µs, e.g. hybrid:200us")
    number = number.strip(_RUST_WHITESPACE)
    # Rust's u64 parse: ASCII digits with an optional '+', no blanks, no underscores.
    digits = number[1:] if number.startswith("+") else number
    if not (digits.isascii() and digits.isdigit()) or int(digits) >= 2**64:
        raise ValueError(head + "the spin budget is a whole number of µs, e.g. hybrid:200us")
    us = int(digits)
    if not 1 <= us <= MAX_SPIN_US:
        raise ValueError(
            head + f"the spin budget is from 1 to {MAX_SPIN_US} µs (0 is `block`)"
        )
    return Wait("hybrid", us * 1000)


#: What Rust's ``str::trim`` strips: Unicode White_Space.
_RUST_WHITESPACE = (
    "\t\n\x0b\x0c\r \x85\xa0\u1680\u2000\u2001\u2002\u2003\u2004\u2005\u2006"
    "\u2007\u2008\u2009\u200a\u2028\u2029\u202f\u205f\u3000"
)


def _rust_debug(spec: str) -> str:
    """The spec quoted as Rust's ``{:?}`` shows a plain string (for the same messages)."""
    out = []
    for ch in spec:
        if ch in ('"', "\\"):
            out.append("\\" + ch)
        elif ch == "\t":
            out.append("\\t")
        elif ch == "\n":
            out.append("\\n")
        elif ch == "\r":
            out.append("\\r")
        elif ch == "\0":
            out.append("\\0")
        elif not ch.isprintable():
            out.append(f"\\u{{{ord(ch):x}}}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def service_name(rig: str, leaf: str) -> str:
    """The protocol-2 service ``rotorhil/<rig>/v2/<leaf>``."""
    return f"rotorhil/{rig}/v2/{leaf}"


def make_config(prefix: str) -> "iox2.config.Config":
    """The daemon's iceoryx2 configuration: the defaults with ``global.prefix`` set, and dead
    nodes cleaned up on node creation and destruction."""
    config = iox2.config.default()
    config.global_cfg.prefix = iox2.FileName.new(prefix)
    config.global_cfg.node.cleanup_dead_nodes_on_creation = True
    config.global_cfg.node.cleanup_dead_nodes_on_destruction = True
    return config


def _open(what: str, build: Callable[[], object]) -> object:
    try:
        return build()
    except Exception as e:  # the binding raises one exception type per failure kind
        raise ClientError(f"iceoryx2: {what}: {type(e).__name__}: {e}") from e


class ControllerClient:
    """A controller's connection to ``rotorhild`` over iceoryx2.

    Opens (or creates, if the daemon is not up yet) the four services of ``rig`` under the
    iceoryx2 prefix ``prefix`` with the settings the daemon uses (safe overflow, subscriber
    buffer 16, history 0), and creates a sensor subscriber, a command publisher, a
    ``sensors-ready`` listener and a ``commands-ready`` notifier. A lockstep daemon starts
    stepping once the subscriber and the publisher exist.

    Use it as a context manager, or call :meth:`close`.
    """

    def __init__(
        self,
        rig: str = DEFAULT_RIG,
        prefix: str = DEFAULT_PREFIX,
        name: str = "rotorhil-py",
        busy_poll: bool = False,
        wait: str = "hybrid",
    ) -> None:
        self.rig = rig
        self.prefix = prefix
        #: How :meth:`next_frame` waits (``busy_poll=True``, deprecated, is ``wait="spin"``).
        self.wait = parse_wait("spin" if busy_poll else wait)
        #: Frames of another protocol version (the first raises ProtocolVersionError).
        self.wrong_version = 0
        #: The run's manifest, once read (:meth:`manifest`).
        self.manifest_read: Optional[Manifest] = None
        #: Real-time frames passed over because a newer one was queued.
        self.skipped = 0
        self._held: Optional[SensorFrame] = None
        #: The last frame returned was a lockstep one (hybrid spins only then).
        self._in_lockstep = False
        self._closed = False
        config = make_config(prefix)
        self._node = _open(
            "node",
            lambda: iox2.NodeBuilder.new()
            .name(iox2.NodeName.new(name))
            .config(config)
            .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
            .create(iox2.ServiceType.Ipc),
        )
        try:
            self._node.try_cleanup_dead_nodes()
        except Exception:  # stale resources of others are best effort, as in Rust
            pass

        def pubsub(leaf: str, payload: type, buffer: int = SUBSCRIBER_BUFFER, history: int = HISTORY) -> object:
            return _open(
                f"{leaf} service",
                lambda: self._node.service_builder(
                    iox2.ServiceName.new(service_name(rig, leaf))
                )
                .publish_subscribe(payload)
                .enable_safe_overflow(True)
                .subscriber_max_buffer_size(buffer)
                .history_size(history)
                .max_publishers(1)  # one daemon, one controller (the daemon's setting)
                .open_or_create(),
            )

        def event(leaf: str) -> object:
            return _open(
                f"{leaf} event",
                lambda: self._node.service_builder(
                    iox2.ServiceName.new(service_name(rig, leaf))
                )
                .event()
                .open_or_create(),
            )

        # The manifest: history 1, so a controller that comes later still gets it.
        self._manifest_service = pubsub("manifest", Manifest, 1, 1)
        self._manifest_port = _open(
            "manifest subscriber",
            lambda: self._manifest_service.subscriber_builder().create(),
        )
        self._sensor_service = pubsub("sensors", SensorFrame)
        self._command_service = pubsub("commands", CommandFrame)
        self._sensors_ready_service = event("sensors-ready")
        self._commands_ready_service = event("commands-ready")
        self._sensors = _open(
            "sensor subscriber",
            lambda: self._sensor_service.subscriber_builder().create(),
        )
        self._commands = _open(
            "command publisher",
            lambda: self._command_service.publisher_builder().create(),
        )
        self._sensors_ready = _open(
            "sensors-ready listener",
            lambda: self._sensors_ready_service.listener_builder().create(),
        )
        self._commands_ready = _open(
            "commands-ready notifier",
            lambda: self._commands_ready_service.notifier_builder().create(),
        )

        # The calls of the per-frame path, bound once.
        self._receive = self._sensors.receive
        self._loan_uninit = getattr(self._commands, "__loan_uninit", self._commands.loan_uninit)
        self._notify = self._commands_ready.notify
        #: The sample the next command goes into and a buffer over its payload: loaned after
        #: each send, while the daemon computes its step, so that the round trip does not wait
        #: for the loan (``None`` when that loan failed; :meth:`send` then loans at once).
        self._loan: Optional[object] = None
        self._loan_buf: Optional[ctypes.Array] = None
        self._preloan()

    def __enter__(self) -> "ControllerClient":
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Releases the ports and the node (the daemon then sees the controller gone)."""
        if self._closed:
            return
        self._closed = True
        loan, self._loan, self._loan_buf = self._loan, None, None
        if loan is not None:
            loan.delete()  # the sample loaned for the next command, before its publisher
        for port in (
            self._commands_ready,
            self._sensors_ready,
            self._commands,
            self._sensors,
            self._manifest_port,
        ):
            port.delete()
        self._node = None

    def daemon_connected(self) -> bool:
        """Whether a daemon's sensor publisher and command subscriber are on the services."""
        sensors = self._sensor_service.dynamic_config
        commands = self._command_service.dynamic_config
        return sensors.number_of_publishers >= 1 and commands.number_of_subscribers >= 1

    def manifest(self, timeout_s: float = 10.0) -> Optional[Manifest]:
        """The run's manifest, waiting up to ``timeout_s`` for the daemon to publish it (at
        once once read); ``None`` when none came. It says what every channel of the frames is:
        index the frames by it, assume no layout."""
        deadline = time.monotonic() + timeout_s
        while True:
            self._poll_manifest()
            if self.manifest_read is not None or time.monotonic() >= deadline:
                return self.manifest_read
            time.sleep(0.001)

    def _poll_manifest(self) -> None:
        """Takes the newest published manifest, if one came."""
        while True:
            try:
                sample = self._manifest_port.receive()
            except Exception as e:
                raise ClientError(f"iceoryx2 receive failed: {type(e).__name__}: {e}") from e
            if sample is None:
                return
            m = Manifest.from_buffer_copy(Manifest.from_address(sample.payload_ptr))
            sample.delete()
            if m.version != PROTOCOL_VERSION:
                raise ProtocolVersionError(m.version)
            self.manifest_read = m

    def _frame_of(self, sample: object) -> Optional[SensorFrame]:
        """A copy of a received sample's frame (the sample released at once), checked against
        the protocol version (:class:`ProtocolVersionError`) and the manifest read (a frame of
        another manifest waits up to 0.2 s for it, else :class:`ClientError`)."""
        frame = _sensor_frame_copy(_sensor_frame_at(sample.payload_ptr))
        sample.delete()
        if frame.version != PROTOCOL_VERSION:
            self.wrong_version += 1
            raise ProtocolVersionError(frame.version)
        m = self.manifest_read
        if m is None or m.id != frame.manifest_id:
            deadline = time.monotonic() + 0.2
            while True:
                self._poll_manifest()
                m = self.manifest_read
                if m is not None and m.id == frame.manifest_id:
                    break
                if time.monotonic() >= deadline:
                    raise ClientError(
                        f"a sensor frame of manifest {frame.manifest_id:08x}, but the manifest "
                        f"read is {0 if m is None else m.id:08x} (and no other came)"
                    )
                time.sleep(0.001)
        return frame

    def try_frame(self) -> Optional[SensorFrame]:
        """The next received frame of this protocol version, without waiting (a copy, so the
        shared-memory sample is released at once); ``None`` when none is there."""
        receive = self._receive
        while True:
            try:
                sample = receive()
            except Exception as e:
                raise ClientError(f"iceoryx2 receive failed: {type(e).__name__}: {e}") from e
            if sample is None:
                return None
            return self._frame_of(sample)

    def _newest_frame(self, sample: Optional[object] = None) -> Optional[SensorFrame]:
        """The next frame to answer without waiting: lockstep (and final) frames in order, of
        real-time frames only the newest queued one (the others counted in ``skipped``).
        ``sample``: one received already (then nothing is held)."""
        if self._held is not None:
            frame, self._held = self._held, None
            return frame
        newest = None
        while True:
            if sample is None:
                frame = self.try_frame()
                if frame is None:
                    return newest
            else:
                frame, sample = self._frame_of(sample), None
            in_order = frame.status & (STATUS_LOCKSTEP | STATUS_FINAL)
            if newest is None:
                if in_order:
                    return frame
                newest = frame
            elif in_order:
                self._held = frame
                return newest
            else:
                self.skipped += 1
                newest = frame

    def next_frame(self, timeout_s: float) -> Optional[SensorFrame]:
        """The next sensor frame to answer, waiting up to ``timeout_s`` by :attr:`wait`:
        polling the subscriber for the spin budget, then blocking on the ``sensors-ready``
        listener. ``None`` when none came. Lockstep frames come in order; behind real time, the
        newest one (see ``skipped``)."""
        frame = None
        if self._held is None:
            try:
                sample = self._receive()
            except Exception as e:
                raise ClientError(f"iceoryx2 receive failed: {type(e).__name__}: {e}") from e
            if sample is not None:
                frame = self._newest_frame(sample)
        if frame is None:
            frame = self._wait_frame(timeout_s)
            if frame is None:
                return None
        self._in_lockstep = bool(frame.status & STATUS_LOCKSTEP)
        return frame

    def _wait_frame(self, timeout_s: float) -> Optional[SensorFrame]:
        """:meth:`next_frame` once no frame was there: the wait by the phases of
        :meth:`Wait.phase_at`, as thresholds on the time waited so far."""
        monotonic_ns = time.monotonic_ns
        start = monotonic_ns()
        timeout_ns = int(timeout_s * 1e9)
        wait = self.wait.between(self._in_lockstep)
        never = timeout_ns + 1
        if wait.mode == "spin":
            block_after, yield_after = never, never
        elif wait.mode == "block":
            block_after, yield_after = 0, 0
        else:
            block_after, yield_after = wait.spin_ns, YIELD_AFTER_NS
        receive = self._receive
        sched_yield = os.sched_yield
        while True:
            if self._held is not None:
                return self._newest_frame()
            try:
                sample = receive()
            except Exception as e:
                raise ClientError(f"iceoryx2 receive failed: {type(e).__name__}: {e}") from e
            if sample is not None:
                frame = self._newest_frame(sample)
                if frame is not None:
                    return frame
                continue  # only frames of another version: poll again at once
            waited = monotonic_ns() - start
            if waited >= timeout_ns:
                return None
            if waited < block_after:  # phase "spin", or "yield" from yield_after on
                if waited >= yield_after:
                    sched_yield()  # a daemon on this CPU gets to run at once
                continue
            left = (timeout_ns - waited) * 1e-9
            try:
                # Wakes on any notification; the activations themselves are not needed (the
                # subscriber is drained above), and stale ones only cost one empty receive.
                self._sensors_ready.timed_wait(iox2.Duration.from_secs_f64(min(left, 0.01)))
            except iox2.ListenerWaitError:
                pass  # interrupted (a signal): poll again

    def _preloan(self) -> None:
        """Loans the sample of the next command now (best effort: :meth:`send` loans one when
        this failed)."""
        try:
            loan = self._loan_uninit()
            self._loan_buf = _CommandBytes.from_address(loan.payload_ptr)
            self._loan = loan
        except Exception:
            self._loan = self._loan_buf = None

    def _take_loan(self) -> Tuple[object, ctypes.Array]:
        """The loaned sample for the command to send now, and a buffer over its payload."""
        loan, buf = self._loan, self._loan_buf
        if loan is None:
            try:
                loan = self._loan_uninit()
            except Exception as e:
                raise ClientError(f"iceoryx2 send failed: {type(e).__name__}: {e}") from e
            buf = _CommandBytes.from_address(loan.payload_ptr)
        self._loan = self._loan_buf = None
        return loan, buf

    def _send_loan(self, loan: object) -> None:
        """Sends the written sample, notifies ``commands-ready`` and loans the next sample."""
        try:
            _sample_mut_send(_assume_init(loan))
        except Exception as e:
            raise ClientError(f"iceoryx2 send failed: {type(e).__name__}: {e}") from e
        try:
            self._notify()
        except Exception:
            pass  # a lost wake-up only delays the daemon by its 1 ms poll
        self._preloan()  # the daemon is stepping now: the loan is off the round trip

    def send_frame(self, frame: CommandFrame) -> None:
        """Sends a command frame as it is and notifies ``commands-ready``."""
        if ctypes.sizeof(frame) != ctypes.sizeof(CommandFrame):
            raise TypeError(f"send_frame: a CommandFrame is needed, not {type(frame).__name__}")
        loan, buf = self._take_loan()
        ctypes.memmove(buf, ctypes.byref(frame), ctypes.sizeof(CommandFrame))
        self._send_loan(loan)

    def send(self, answers_step: int, currents_a: Sequence[float]) -> None:
        """Sends the command answering the sensor frame ``answers_step``: one current per axis
        of the manifest, in its order; the frame of :meth:`CommandFrame.new`, packed straight
        into the loaned sample (no ``CommandFrame`` object). Raises :class:`ValueError` for
        another number of currents than the manifest's axes (or no manifest read yet), and
        :class:`TypeError` for a step that is no ``u64`` or currents that are no floats."""
        m = self.manifest_read
        n = len(currents_a)
        if m is None or n != m.axis_count:
            raise ValueError(
                f"send: {n} currents, but "
                + ("no manifest was read yet" if m is None else f"the manifest has {m.axis_count} axes")
            )
        loan = self._loan
        if loan is None:
            loan, buf = self._take_loan()
        else:
            buf = self._loan_buf
            self._loan = self._loan_buf = None
        try:
            _pack_command(
                buf, 0, PROTOCOL_VERSION, n, answers_step, _monotonic_ns(), *currents_a, *_ZEROS[n:]
            )
        except struct.error as e:
            self._loan, self._loan_buf = loan, buf  # unsent: kept for the next command
            raise TypeError(f"send: {e}") from e
        self._send_loan(loan)


#: A view of a received sensor frame (``SensorFrame.from_address``) and its copy.
_sensor_frame_at = SensorFrame.from_address
_sensor_frame_copy = SensorFrame.from_buffer_copy
#: The bytes of a loaned command sample, as :meth:`ControllerClient.send` packs them.
_CommandBytes = ctypes.c_char * ctypes.sizeof(CommandFrame)
_pack_command = _COMMAND_STRUCT.pack_into
_monotonic_ns = time.monotonic_ns
#: The unused current entries of a command.
_ZEROS = (0.0,) * MAX_AXES


@dataclasses.dataclass
class RunStats:
    """What :func:`run_controller` saw."""

    #: Frames answered.
    frames: int = 0
    #: Jumps in the step sequence (frames the controller never saw).
    gaps: int = 0
    #: Frames skipped because their step was answered already.
    repeated: int = 0
    #: The daemon's final frame arrived (``False``: timed out waiting for a frame).
    final: bool = False
    #: The step of the last frame answered.
    last_step: Optional[int] = None
    #: Frames with ``STATUS_IN_CONTACT`` (the rotor on its touchdown bearing).
    in_contact: int = 0
    #: The run id of the frames (``SensorFrame.run_id``), and how many new runs began (the
    #: daemon restarted under a running controller).
    run_id: Optional[int] = None
    new_runs: int = 0


def run_controller(
    client: ControllerClient,
    step: Callable[[SensorFrame], Sequence[float]],
    timeout_s: float = 10.0,
    max_frames: Optional[int] = None,
    on_new_run: Optional[Callable[[], None]] = None,
) -> RunStats:
    """Answers every sensor frame with ``step(frame) -> currents_a`` (one per manifest axis), once per
    step in order (a frame whose step was answered already is skipped), until the daemon's
    ``STATUS_FINAL`` frame, ``max_frames`` answers, or no frame for ``timeout_s`` seconds
    (``RunStats.final`` is then ``False``). A frame with another ``run_id`` than before starts
    a new run (the daemon restarted: its steps begin at 0 again): what was answered is
    forgotten, a line is logged to stderr, and ``on_new_run()`` resets the controller's state.

    The loop is the round trip of a lockstep run, so it keeps its state in locals (written to
    the returned :class:`RunStats` at the end, also when ``step`` raises)."""
    stats = RunStats()
    next_frame = client.next_frame
    send = client.send
    frames = gaps = repeated = in_contact = new_runs = 0
    last_step: Optional[int] = None
    run_id: Optional[int] = None
    final = False
    try:
        while max_frames is None or frames < max_frames:
            frame = next_frame(timeout_s)
            if frame is None:
                break
            frame_run = frame.run_id
            if frame_run != run_id and frame_run != 0:
                if run_id is not None:
                    print(
                        f"rotorhil_client: a new run (id {frame_run:08x}, was {run_id:08x}) "
                        f"starts at step {frame.step}: the controller's state is reset",
                        file=sys.stderr,
                    )
                    new_runs += 1
                    last_step = None
                    if on_new_run is not None:
                        on_new_run()
                run_id = frame_run
            status = frame.status
            if status & STATUS_FINAL:
                final = True
                break
            frame_step = frame.step
            if last_step is not None:
                if frame_step <= last_step:
                    repeated += 1
                    continue
                if frame_step != last_step + 1:
                    gaps += 1
            last_step = frame_step
            if status & STATUS_IN_CONTACT:
                in_contact += 1
            send(frame_step, step(frame))
            frames += 1
    finally:
        stats.frames, stats.gaps, stats.repeated, stats.final = frames, gaps, repeated, final
        stats.last_step, stats.in_contact = last_step, in_contact
        stats.run_id, stats.new_runs = run_id, new_runs
    return stats
