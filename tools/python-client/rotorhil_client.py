"""A Python controller client for ``rotorhild`` over iceoryx2 (see ``docs/protocol.md``).

The daemon publishes one :class:`SensorFrame` per plant step on ``rotorhil/<rig>/sensors`` and
notifies ``rotorhil/<rig>/sensors-ready``; a controller answers every frame with one
:class:`CommandFrame` on ``rotorhil/<rig>/commands`` (``answers_step`` = the frame's ``step``)
and notifies ``rotorhil/<rig>/commands-ready``. This module is the Python counterpart of the
Rust ``rotorhil_iceoryx2::ControllerClient``:

- the two frames as ``ctypes.Structure`` types whose layout is the Rust ``#[repr(C)]`` layout
  of ``plugins/protocol/src/lib.rs`` and whose ``type_name()`` is the Rust ``#[type_name]``
  (iceoryx2 refuses to connect ports whose payload type names, sizes or alignments differ);
- :class:`ControllerClient`, which opens the four services with the daemon's settings, waits
  for the next frame by a wait mode (:func:`parse_wait`: ``block`` on the event listener,
  ``spin`` polling, or ``hybrid``, spin then block, the default), and sends commands;
- :func:`run_controller`, the loop every controller needs: answer each frame once, in step
  order, and stop on the daemon's ``STATUS_FINAL`` frame.

It needs the iceoryx2 wheel of exactly the daemon's version, ``pip install iceoryx2==0.10.0``
(iceoryx2 versions do not interoperate). Example::

    import rotorhil_client as rh

    with rh.ControllerClient(rig="rk4", prefix="rotorhil") as client:
        stats = rh.run_controller(client, lambda f: (-7000.0 * f.amb_x_m, -7000.0 * f.amb_y_m))

Units are SI (m, A, rad/s, ns); the currents are the AMB's *control* currents I_c (the coils
carry I_b ± I_c), limited to ±(amplifier limit − bias) = ±2.5 A on the built-in rig.
"""

from __future__ import annotations

import ctypes
import dataclasses
import os
import sys
import time
from typing import Callable, Optional, Tuple

import iceoryx2 as iox2

#: The iceoryx2 version the daemon is built with (``iceoryx2 = "=0.10.0"``).
ICEORYX2_VERSION = "0.10.0"

#: Version of both frames; frames of another version are dropped (and counted).
PROTOCOL_VERSION = 1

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
    """What the daemon publishes at every step (112 bytes, ``rotorhil::SensorFrame::v1``)."""

    _fields_ = [
        ("version", ctypes.c_uint16),
        ("status", ctypes.c_uint16),
        ("run_id", ctypes.c_uint32),  # random, nonzero, new at every daemon start
        ("step", ctypes.c_uint64),
        ("sim_time_ns", ctypes.c_uint64),
        ("publish_monotonic_ns", ctypes.c_uint64),
        ("amb_x_m", ctypes.c_double),
        ("amb_y_m", ctypes.c_double),
        ("disk_x_m", ctypes.c_double),
        ("disk_y_m", ctypes.c_double),
        ("amb_x_code", ctypes.c_int32),
        ("amb_y_code", ctypes.c_int32),
        ("disk_x_code", ctypes.c_int32),
        ("disk_y_code", ctypes.c_int32),
        ("coil_current_x_a", ctypes.c_double),
        ("coil_current_y_a", ctypes.c_double),
        ("speed_rad_per_s", ctypes.c_double),
        ("rotor_angle_rad", ctypes.c_double),
    ]

    @staticmethod
    def type_name() -> str:
        """The iceoryx2 payload type name; must equal the Rust ``#[type_name]``."""
        return "rotorhil::SensorFrame::v1"

    def __repr__(self) -> str:
        fields = ", ".join(f"{name}={getattr(self, name)!r}" for name, _ in self._fields_)
        return f"SensorFrame({fields})"


class CommandFrame(ctypes.Structure):
    """What a controller sends back (40 bytes, ``rotorhil::CommandFrame::v1``)."""

    _fields_ = [
        ("version", ctypes.c_uint16),
        ("reserved", ctypes.c_uint16 * 3),
        ("answers_step", ctypes.c_uint64),
        ("send_monotonic_ns", ctypes.c_uint64),
        ("current_x_a", ctypes.c_double),
        ("current_y_a", ctypes.c_double),
    ]

    @staticmethod
    def type_name() -> str:
        """The iceoryx2 payload type name; must equal the Rust ``#[type_name]``."""
        return "rotorhil::CommandFrame::v1"

    @classmethod
    def new(
        cls,
        answers_step: int,
        current_x_a: float,
        current_y_a: float,
        send_monotonic_ns: Optional[int] = None,
    ) -> "CommandFrame":
        """A command of this protocol version, stamped with ``CLOCK_MONOTONIC`` by default."""
        if send_monotonic_ns is None:
            send_monotonic_ns = time.monotonic_ns()
        return cls(
            version=PROTOCOL_VERSION,
            answers_step=answers_step,
            send_monotonic_ns=send_monotonic_ns,
            current_x_a=current_x_a,
            current_y_a=current_y_a,
        )


def _check_layout() -> None:
    """The sizes and offsets of the protocol tables (and of the Rust and C types)."""
    assert ctypes.sizeof(SensorFrame) == 112 and ctypes.alignment(SensorFrame) == 8
    assert ctypes.sizeof(CommandFrame) == 40 and ctypes.alignment(CommandFrame) == 8
    offsets = {
        (SensorFrame, "run_id"): 4,
        (SensorFrame, "step"): 8,
        (SensorFrame, "amb_x_m"): 32,
        (SensorFrame, "disk_x_m"): 48,
        (SensorFrame, "amb_x_code"): 64,
        (SensorFrame, "coil_current_x_a"): 80,
        (SensorFrame, "speed_rad_per_s"): 96,
        (SensorFrame, "rotor_angle_rad"): 104,
        (CommandFrame, "answers_step"): 8,
        (CommandFrame, "send_monotonic_ns"): 16,
        (CommandFrame, "current_x_a"): 24,
        (CommandFrame, "current_y_a"): 32,
    }
    for (ty, field), offset in offsets.items():
        assert getattr(ty, field).offset == offset, (ty.__name__, field)


_check_layout()


class ClientError(RuntimeError):
    """Opening the services, receiving or sending failed."""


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
    """The service ``rotorhil/<rig>/<leaf>``."""
    return f"rotorhil/{rig}/{leaf}"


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
        #: Frames of another protocol version, dropped.
        self.wrong_version = 0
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

        def pubsub(leaf: str, payload: type) -> object:
            return _open(
                f"{leaf} service",
                lambda: self._node.service_builder(
                    iox2.ServiceName.new(service_name(rig, leaf))
                )
                .publish_subscribe(payload)
                .enable_safe_overflow(True)
                .subscriber_max_buffer_size(SUBSCRIBER_BUFFER)
                .history_size(HISTORY)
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

    def __enter__(self) -> "ControllerClient":
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Releases the ports and the node (the daemon then sees the controller gone)."""
        if self._closed:
            return
        self._closed = True
        for port in (self._commands_ready, self._sensors_ready, self._commands, self._sensors):
            port.delete()
        self._node = None

    def daemon_connected(self) -> bool:
        """Whether a daemon's sensor publisher and command subscriber are on the services."""
        sensors = self._sensor_service.dynamic_config
        commands = self._command_service.dynamic_config
        return sensors.number_of_publishers >= 1 and commands.number_of_subscribers >= 1

    def try_frame(self) -> Optional[SensorFrame]:
        """The next received frame of this protocol version, without waiting (a copy, so the
        shared-memory sample is released at once); ``None`` when none is there."""
        while True:
            try:
                sample = self._sensors.receive()
            except Exception as e:
                raise ClientError(f"iceoryx2 receive failed: {type(e).__name__}: {e}") from e
            if sample is None:
                return None
            frame = SensorFrame.from_buffer_copy(sample.payload().contents)
            sample.delete()
            if frame.version == PROTOCOL_VERSION:
                return frame
            self.wrong_version += 1

    def _newest_frame(self) -> Optional[SensorFrame]:
        """The next frame to answer without waiting: lockstep (and final) frames in order, of
        real-time frames only the newest queued one (the others counted in ``skipped``)."""
        if self._held is not None:
            frame, self._held = self._held, None
            return frame
        newest = None
        while True:
            frame = self.try_frame()
            if frame is None:
                return newest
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
        start = time.monotonic_ns()
        timeout_ns = int(timeout_s * 1e9)
        wait = self.wait.between(self._in_lockstep)
        while True:
            frame = self._newest_frame()
            if frame is not None:
                self._in_lockstep = bool(frame.status & STATUS_LOCKSTEP)
                return frame
            waited = time.monotonic_ns() - start
            if waited >= timeout_ns:
                return None
            phase = wait.phase_at(waited)
            if phase == "spin":
                continue
            if phase == "yield":
                os.sched_yield()  # a daemon on this CPU gets to run at once
                continue
            left = (timeout_ns - waited) * 1e-9
            try:
                # Wakes on any notification; the activations themselves are not needed (the
                # subscriber is drained above), and stale ones only cost one empty receive.
                self._sensors_ready.timed_wait(iox2.Duration.from_secs_f64(min(left, 0.01)))
            except iox2.ListenerWaitError:
                pass  # interrupted (a signal): poll again

    def send_frame(self, frame: CommandFrame) -> None:
        """Sends a command frame as it is and notifies ``commands-ready``."""
        try:
            self._commands.send_copy(frame)
        except Exception as e:
            raise ClientError(f"iceoryx2 send failed: {type(e).__name__}: {e}") from e
        try:
            self._commands_ready.notify()
        except Exception:
            pass  # a lost wake-up only delays the daemon by its 1 ms poll

    def send(self, answers_step: int, current_x_a: float, current_y_a: float) -> None:
        """Sends the command answering the sensor frame ``answers_step``."""
        self.send_frame(CommandFrame.new(answers_step, current_x_a, current_y_a))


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
    step: Callable[[SensorFrame], Tuple[float, float]],
    timeout_s: float = 10.0,
    max_frames: Optional[int] = None,
    on_new_run: Optional[Callable[[], None]] = None,
) -> RunStats:
    """Answers every sensor frame with ``step(frame) -> (current_x_a, current_y_a)``, once per
    step in order (a frame whose step was answered already is skipped), until the daemon's
    ``STATUS_FINAL`` frame, ``max_frames`` answers, or no frame for ``timeout_s`` seconds
    (``RunStats.final`` is then ``False``). A frame with another ``run_id`` than before starts
    a new run (the daemon restarted: its steps begin at 0 again): what was answered is
    forgotten, a line is logged to stderr, and ``on_new_run()`` resets the controller's state."""
    stats = RunStats()
    while max_frames is None or stats.frames < max_frames:
        frame = client.next_frame(timeout_s)
        if frame is None:
            return stats
        if frame.run_id != 0 and frame.run_id != stats.run_id:
            if stats.run_id is not None:
                print(
                    f"rotorhil_client: a new run (id {frame.run_id:08x}, was {stats.run_id:08x}) "
                    f"starts at step {frame.step}: the controller's state is reset",
                    file=sys.stderr,
                )
                stats.new_runs += 1
                stats.last_step = None
                if on_new_run is not None:
                    on_new_run()
            stats.run_id = frame.run_id
        if frame.status & STATUS_FINAL:
            stats.final = True
            return stats
        if stats.last_step is not None:
            if frame.step <= stats.last_step:
                stats.repeated += 1
                continue
            if frame.step != stats.last_step + 1:
                stats.gaps += 1
        stats.last_step = frame.step
        if frame.status & STATUS_IN_CONTACT:
            stats.in_contact += 1
        current_x_a, current_y_a = step(frame)
        client.send(frame.step, current_x_a, current_y_a)
        stats.frames += 1
    return stats
