"""Tests of the Python client without a daemon: an in-process stand-in for ``rotorhild`` (its
sensor publisher and command subscriber on the same services), and the fast PD against
:class:`pd_controller.PdAxis`. Run: ``python3 -m unittest tools/python-client/test_client.py``
(needs the ``iceoryx2==0.10.0`` wheel)."""

from __future__ import annotations

import ctypes
import math
import os
import random
import sys
import time
import unittest
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import iceoryx2 as iox2  # noqa: E402

import pd_controller as pdc  # noqa: E402
import rotorhil_client as rh  # noqa: E402


def manifest(axes: int = 2, manifest_id_salt: int = 0) -> rh.Manifest:
    """A manifest of ``axes`` radial axes, axis i driven by sensor ``axes - 1 - i`` (reversed,
    so an index mix-up shows), alternating x and y."""
    m = rh.Manifest(version=rh.PROTOCOL_VERSION, sensor_count=axes, axis_count=axes, step_ns=50_000)
    m.rig_name_bytes = b"fake"
    for i in range(axes):
        s = axes - 1 - i
        angle = 0.0 if i % 2 == 0 else math.pi / 2
        m.axis_table[i].name_bytes = f"axis{i}".encode()
        m.axis_table[i].sensor = s
        m.axis_table[i].angle_rad = angle
        m.axis_table[i].current_limit_a = 2.5
        m.sensor_table[s].name_bytes = f"sensor{s}".encode()
        m.sensor_table[s].axis = i
        m.sensor_table[s].angle_rad = angle
    m.id = 0x1234 + axes + manifest_id_salt
    return m


class FakeDaemon:
    """The daemon's ports: a manifest and a sensor publisher, and a command subscriber."""

    def __init__(self, prefix: str, rig: str = rh.DEFAULT_RIG) -> None:
        config = rh.make_config(prefix)
        self.node = (
            iox2.NodeBuilder.new()
            .name(iox2.NodeName.new("fake-daemon"))
            .config(config)
            .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
            .create(iox2.ServiceType.Ipc)
        )

        def pubsub(leaf, payload, buffer=rh.SUBSCRIBER_BUFFER, history=rh.HISTORY):
            return (
                self.node.service_builder(iox2.ServiceName.new(rh.service_name(rig, leaf)))
                .publish_subscribe(payload)
                .enable_safe_overflow(True)
                .subscriber_max_buffer_size(buffer)
                .history_size(history)
                .max_publishers(1)
                .open_or_create()
            )

        self.manifest = manifest()
        self.manifests = pubsub("manifest", rh.Manifest, 1, 1).publisher_builder().create()
        self.manifests.send_copy(self.manifest)

        self.sensors = pubsub("sensors", rh.SensorFrame).publisher_builder().create()
        self.commands = pubsub("commands", rh.CommandFrame).subscriber_builder().create()

    def publish(self, step: int, status: int = rh.STATUS_LOCKSTEP, version: int = 2, run_id=7):
        m = self.manifest
        frame = rh.SensorFrame(
            version=version,
            status=status,
            run_id=run_id,
            step=step,
            sensor_count=m.sensor_count,
            axis_count=m.axis_count,
            manifest_id=m.id,
        )
        frame.sensor_m[0] = step * 1e-6
        self.sensors.send_copy(frame)

    def commands_received(self) -> list[bytes]:
        out = []
        while True:
            sample = self.commands.receive()
            if sample is None:
                return out
            out.append(ctypes.string_at(sample.payload_ptr, ctypes.sizeof(rh.CommandFrame)))
            sample.delete()

    def close(self) -> None:
        self.commands.delete()
        self.sensors.delete()
        self.manifests.delete()


class ClientTest(unittest.TestCase):
    def setUp(self) -> None:
        self.prefix = f"rhpytest{os.getpid()}x{random.randrange(1 << 30)}"
        self.client = rh.ControllerClient(prefix=self.prefix, wait="spin")
        self.daemon = FakeDaemon(self.prefix)
        self.assertEqual(self.client.manifest(1.0).id, self.daemon.manifest.id)

    def tearDown(self) -> None:
        self.client.close()
        self.daemon.close()

    def test_send_puts_exactly_the_bytes_of_command_frame_new_on_the_wire(self) -> None:
        before = time.monotonic_ns()
        self.client.send(41, [0.125, -2.5])
        after = time.monotonic_ns()
        self.client.send(42, [-0.0, 1])  # an int current, as ctypes takes it
        got = self.daemon.commands_received()
        self.assertEqual(len(got), 2)
        first = rh.CommandFrame.from_buffer_copy(got[0])
        self.assertTrue(before <= first.send_monotonic_ns <= after)
        want = rh.CommandFrame.new(41, [0.125, -2.5], send_monotonic_ns=first.send_monotonic_ns)
        self.assertEqual(got[0], bytes(want))
        second = rh.CommandFrame.from_buffer_copy(got[1])
        want = rh.CommandFrame.new(42, [-0.0, 1.0], send_monotonic_ns=second.send_monotonic_ns)
        self.assertEqual(got[1], bytes(want))

    def test_send_frame_sends_the_frame_as_it_is(self) -> None:
        frame = rh.CommandFrame.new(5, [1.0, 2.0], send_monotonic_ns=123)
        frame.reserved[1] = 9
        self.client.send_frame(frame)
        self.assertEqual(self.daemon.commands_received(), [bytes(frame)])

    def test_a_bad_argument_raises_and_keeps_the_loan(self) -> None:
        with self.assertRaises(TypeError):
            self.client.send(1.5, [0.0, 0.0])
        with self.assertRaises(TypeError):
            self.client.send(1, ["a", 0.0])
        with self.assertRaises(ValueError):
            self.client.send(1, [0.0])  # the manifest has two axes
        with self.assertRaises(TypeError):
            self.client.send_frame(rh.SensorFrame())
        self.assertEqual(self.daemon.commands_received(), [])
        for step in range(50):  # more than the publisher's loans: none leaked
            self.client.send(step, [0.0, 0.0])
            self.assertEqual(len(self.daemon.commands_received()), 1)

    def test_lockstep_frames_come_in_order_and_a_wrong_version_is_refused(self) -> None:
        self.daemon.publish(0)
        self.daemon.publish(1)
        self.daemon.publish(2, version=3)
        self.assertEqual(self.client.next_frame(1.0).step, 0)
        self.assertEqual(self.client.next_frame(1.0).step, 1)
        with self.assertRaisesRegex(rh.ProtocolVersionError, "protocol version 3, this client speaks 2"):
            self.client.next_frame(1.0)
        self.assertEqual(self.client.wrong_version, 1)
        self.assertIsNone(self.client.next_frame(0.001))
        self.assertIsNone(self.client.try_frame())

    def test_a_frame_of_another_manifest_is_refused(self) -> None:
        self.daemon.manifest = manifest(2, manifest_id_salt=1)  # frames of a manifest never sent
        self.daemon.publish(0)
        with self.assertRaisesRegex(rh.ClientError, "manifest"):
            self.client.next_frame(1.0)

    def test_behind_real_time_the_newest_frame_comes(self) -> None:
        for step in range(4):
            self.daemon.publish(step, status=0)
        self.daemon.publish(4, status=rh.STATUS_FINAL)
        self.assertEqual(self.client.next_frame(1.0).step, 3)
        self.assertEqual(self.client.skipped, 3)
        self.assertEqual(self.client.next_frame(1.0).status, rh.STATUS_FINAL)

    def test_run_controller_answers_every_frame_and_counts(self) -> None:
        for step in (0, 1, 1, 3):
            self.daemon.publish(step, status=rh.STATUS_LOCKSTEP | (step == 3) * rh.STATUS_IN_CONTACT)
        self.daemon.publish(0, run_id=8)  # a new run
        self.daemon.publish(1, status=rh.STATUS_FINAL, run_id=8)
        resets = []
        stats = rh.run_controller(
            self.client, lambda f: [f.sensor_m[0], -f.sensor_m[0]], 1.0, None, lambda: resets.append(1)
        )
        self.assertEqual(
            (stats.frames, stats.gaps, stats.repeated, stats.in_contact, stats.new_runs),
            (4, 1, 1, 1, 1),
        )
        self.assertTrue(stats.final)
        self.assertEqual((stats.run_id, stats.last_step, resets), (8, 0, [1]))
        got = [rh.CommandFrame.from_buffer_copy(b) for b in self.daemon.commands_received()]
        self.assertEqual([c.answers_step for c in got], [0, 1, 3, 0])
        self.assertEqual([c.current_a[0] for c in got], [0.0, 1e-6, 3e-6, 0.0])
        self.assertEqual({c.axis_count for c in got}, {2})

    def test_every_wait_mode_times_out(self) -> None:
        for spec in ("block", "spin", "hybrid", "hybrid:1us"):
            self.client.wait = rh.parse_wait(spec)
            start = time.monotonic()
            self.assertIsNone(self.client.next_frame(0.02))
            self.assertGreaterEqual(time.monotonic() - start, 0.02, spec)
            self.daemon.publish(9)
            self.assertEqual(self.client.next_frame(1.0).step, 9, spec)


class PdManifestTest(unittest.TestCase):
    def test_every_axis_gets_its_own_sensor_and_the_integral_goes_to_vertical_axes(self) -> None:
        for n in (2, 4, 6):
            axes = pdc.axes_of(manifest(n))
            self.assertEqual([s for s, _, _ in axes], list(range(n - 1, -1, -1)))
            self.assertEqual([k for _, k, _ in axes], [0.0, 1.0] * (n // 2))

    def test_an_axis_without_a_sensor_is_refused(self) -> None:
        m = manifest(2)
        m.axis_table[1].sensor = rh.NO_INDEX
        with self.assertRaisesRegex(ValueError, "axis1"):
            pdc.axes_of(m)


class PdPairTest(unittest.TestCase):
    def test_pd_pair_is_pd_axis_bit_for_bit(self) -> None:
        rng = random.Random(11)
        for lowpass in (1500.0, 0.0):
            args = (7000.0, 20.0, 50e-6, lowpass, 2.5)
            axes = [pdc.PdAxis(*args, 0.0), pdc.PdAxis(*args, 2e5)]
            pair = pdc.pd_pair(*args, 0.0, 2e5)
            for k in range(20_000):
                x, y = rng.gauss(0, 2e-4), rng.gauss(-1e-4, 3e-4)
                if k % 997 == 0:
                    x = math.nan
                if k % 1499 == 0:
                    y = -math.inf
                want = (axes[0].step(x), axes[1].step(y))
                got = pair(x, y)
                self.assertEqual(
                    [v.hex() for v in got], [v.hex() for v in want], (lowpass, k, x, y)
                )


if __name__ == "__main__":
    unittest.main()
