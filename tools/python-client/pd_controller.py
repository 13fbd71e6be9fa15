#!/usr/bin/env python3
"""An example controller for ``rotorhild``: a discrete PD per AMB axis, in Python.

It reads the daemon's manifest and drives every current axis it lists from that axis's own
position sensor (decentralised): no channel layout is assumed, so it runs any rig. The step and
each axis's current limit come from the manifest too. Per axis, at every sensor frame k with the
axis sensor's displacement x_k (m):

    v_k = (x_k - x_{k-1}) / T                  backward difference, T = the rig's step
    d_k = d_{k-1} + a (v_k - d_{k-1})          first-order low-pass, a = T / (T + 1/(2π f_d))
    I_k = clip(-(K_P x_k + K_D d_k + S_k), ±I_max)   the control current answering frame k
    S_{k+1} = S_k + K_I x_k T                  vertical (y-like) axes only, while I_k is not clipped

with the sign convention of the daemon's own controllers (``config/controller-b.toml``: the
current command is −G times the displacement, negative feedback). The default gains are the
thesis' PD (controller A, Table VII) in its units times the total gain K_t = 1e-4:
K_P = 70 A/µm · K_t = 7000 A/m and K_D = 0.2 A·s/µm · K_t = 20 A·s/m, on both axes.
The rate low-pass corner f_d defaults to 5 kHz, so that the same defaults levitate both built-in
rigs (the thesis rig and the two-AMB rig, whose motor-end bending mode near 417 Hz a 1.5 kHz
corner destabilises).

The PD alone leaves the rotor's weight to the proportional term: on the RK-4 rig the AMB sensor
then sits about 128 µm low (peaks of 186 µm) against the 0.2 mm touchdown clearance. So, like
the thesis' controllers (section 4.4), y has an integral term for the weight, by default
K_I = 2e5 A/(m·s) (the thesis' 1e3 A/(m·s) takes seconds to lift the rotor); it removes the sag
within about 0.1 s. ``--ki-y-a-per-m-s 0`` gives the plain PD.

Run the daemon and this, in either order::

    rotorhild --mode lockstep --controller external --transport iceoryx2 --steps 20000 &
    python3 tools/python-client/pd_controller.py

It answers every frame and exits 0 on the daemon's final frame (1 if no frame comes for
``--timeout`` seconds).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import rotorhil_client as rh  # noqa: E402


class PdAxis:
    """One axis of the discrete PD, with an optional integral term (state: the last
    displacement, the filtered rate and the integral)."""

    def __init__(
        self,
        kp: float,
        kd: float,
        step_s: float,
        rate_lowpass_hz: float,
        limit: float,
        ki: float = 0.0,
    ):
        self.kp = kp
        self.kd = kd
        self.ki = ki
        self.integral = 0.0
        self.step_s = step_s
        self.limit = limit
        if rate_lowpass_hz > 0.0:
            tau = 1.0 / (2.0 * math.pi * rate_lowpass_hz)
            self.alpha = step_s / (step_s + tau)
        else:
            self.alpha = 1.0  # no filter: the raw backward difference
        self.last_x: float | None = None
        self.rate = 0.0

    def step(self, x: float) -> float:
        """The control current (A) for the displacement ``x`` (m)."""
        if not math.isfinite(x):
            x = 0.0 if self.last_x is None else self.last_x
        if self.last_x is not None:
            raw = (x - self.last_x) / self.step_s
            self.rate += self.alpha * (raw - self.rate)
        self.last_x = x
        pd = self.kp * x + self.kd * self.rate
        current = -(pd + self.integral)
        if abs(current) < self.limit:
            # Anti-windup: integrate only while the output is not saturated.
            self.integral += self.ki * x * self.step_s
        return max(-self.limit, min(self.limit, current))


def pd_pair(
    kp: float,
    kd: float,
    step_s: float,
    rate_lowpass_hz: float,
    limit: float,
    ki_x: float = 0.0,
    ki_y: float = 0.0,
):
    """Both axes of :class:`PdAxis` in one function on plain floats, for the per-frame path:
    ``step(x, y) -> (current_x, current_y)``, the same arithmetic in the same order (so the
    same bits) as ``PdAxis(..., ki_x).step(x), PdAxis(..., ki_y).step(y)``, with the state in
    closure cells instead of attributes."""
    alpha = PdAxis(kp, kd, step_s, rate_lowpass_hz, limit).alpha
    neg_limit = -limit
    isfinite = math.isfinite
    last_x = last_y = None
    rate_x = rate_y = 0.0
    integral_x = integral_y = 0.0

    def step(x: float, y: float) -> tuple[float, float]:
        nonlocal last_x, last_y, rate_x, rate_y, integral_x, integral_y
        if not isfinite(x):
            x = 0.0 if last_x is None else last_x
        if last_x is not None:
            rate_x += alpha * ((x - last_x) / step_s - rate_x)
        last_x = x
        cx = -(kp * x + kd * rate_x + integral_x)
        if abs(cx) < limit:
            integral_x += ki_x * x * step_s
        if not isfinite(y):
            y = 0.0 if last_y is None else last_y
        if last_y is not None:
            rate_y += alpha * ((y - last_y) / step_s - rate_y)
        last_y = y
        cy = -(kp * y + kd * rate_y + integral_y)
        if abs(cy) < limit:
            integral_y += ki_y * y * step_s
        # max(-limit, min(limit, c)), NaN included, without the two calls.
        cx = cx if cx < limit else limit
        cy = cy if cy < limit else limit
        return (cx if cx > neg_limit else neg_limit), (cy if cy > neg_limit else neg_limit)

    return step


def _wait_spec(spec: str) -> rh.Wait:
    """``--wait``: the client's mirror of the one wait-spec parser."""
    try:
        return rh.parse_wait(spec)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from e


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        description="A discrete PD on the AMB sensor, as an external controller of rotorhild "
        "over iceoryx2 " + rh.ICEORYX2_VERSION,
    )
    p.add_argument("--rig", default=rh.DEFAULT_RIG, help="rig name (rig.name; default %(default)s)")
    p.add_argument(
        "--prefix",
        default=rh.DEFAULT_PREFIX,
        help="iceoryx2 prefix, the daemon's --iceoryx2-prefix (default %(default)s)",
    )
    p.add_argument(
        "--kp-a-per-m",
        type=float,
        default=7000.0,
        help="proportional gain K_P (A/m; default %(default)s = 70 A/um x K_t 1e-4)",
    )
    p.add_argument(
        "--kd-a-s-per-m",
        type=float,
        default=20.0,
        help="derivative gain K_D (A s/m; default %(default)s = 0.2 A s/um x K_t 1e-4)",
    )
    p.add_argument(
        "--ki-y-a-per-m-s",
        type=float,
        default=2.0e5,
        help="integral gain on y only, for the rotor's weight (A/(m s); 0: plain PD; "
        "default %(default)s)",
    )
    p.add_argument(
        "--rate-lowpass-hz",
        type=float,
        # 5 kHz, not the 1.5 kHz of the thesis' B: on the two-AMB rig a 1.5 kHz corner lags
        # the derivative enough at the ~417 Hz bending mode (motor-end AMB, its sensor not
        # collocated with its force) to destabilise it, and the rotor lands on its touchdown
        # bearing; at 5 kHz both built-in rigs levitate with the same defaults
        # (tools/ctrl/tests/python_e2e.rs), as B2's motor-end section does (controller-b2.toml).
        default=5000.0,
        help="corner of the low-pass on the derivative (Hz; 0: none; default %(default)s)",
    )
    p.add_argument(
        "--manifest-timeout",
        type=float,
        default=10.0,
        help="how long to wait for the daemon's manifest (s; default %(default)s)",
    )
    p.add_argument(
        "--steps",
        type=int,
        default=None,
        help="answer at most this many frames, then exit (default: until the final frame)",
    )
    p.add_argument(
        "--timeout",
        type=float,
        default=10.0,
        help="give up when no frame comes for this long (s; default %(default)s)",
    )
    p.add_argument(
        "--wait",
        default="hybrid",
        type=_wait_spec,
        help="how to wait for a frame: block, spin, or hybrid[:<N>us] (spin up to N us, default "
        "200, then block on the sensor event; default %(default)s); see docs/protocol.md",
    )
    # Deprecated: --wait spin (kept so existing scripts run).
    p.add_argument("--busy-poll", action="store_true", help=argparse.SUPPRESS)
    return p.parse_args(argv)


def axes_of(manifest: rh.Manifest) -> list[tuple[int, float, float]]:
    """(position sensor, integral gain factor, current limit) of every manifest axis: the
    weight acts along y, so an axis nearer y (|sin| > |cos| of its angle) gets the integral."""
    out = []
    for i, a in enumerate(manifest.axes()):
        if a.sensor == rh.NO_INDEX or a.sensor >= manifest.sensor_count:
            raise ValueError(f"the manifest's axis {i} ({a.name}) has no position sensor")
        vertical = abs(math.sin(a.angle_rad)) > abs(math.cos(a.angle_rad))
        out.append((a.sensor, 1.0 if vertical else 0.0, a.current_limit_a))
    return out


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)

    try:
        client = rh.ControllerClient(
            rig=args.rig,
            prefix=args.prefix,
            name="rotorhil-pd-py",
            wait="spin" if args.busy_poll else str(args.wait),
        )
    except rh.ClientError as e:
        print(f"pd_controller: error: {e}", file=sys.stderr)
        return 1
    with client:
        # Scripts and tests may start the daemon once this line is out.
        print(
            f"pd_controller: ready on rotorhil/{args.rig} (prefix {args.prefix}, wait {client.wait})",
            file=sys.stderr,
        )
        try:
            manifest = client.manifest(args.manifest_timeout)
        except rh.ClientError as e:
            print(f"pd_controller: error: {e}", file=sys.stderr)
            return 1
        if manifest is None:
            print(f"pd_controller: error: no manifest for {args.manifest_timeout} s", file=sys.stderr)
            return 1
        try:
            axes = axes_of(manifest)
        except ValueError as e:
            print(f"pd_controller: error: {e}", file=sys.stderr)
            return 1
        step_s = manifest.step_ns * 1e-9
        print(
            f"pd_controller: rig {manifest.rig_name}: "
            + ", ".join(f"{a.name} from {manifest.sensor_table[a.sensor].name}" for a in manifest.axes()),
            file=sys.stderr,
        )

        def new_pds():
            return [
                PdAxis(
                    args.kp_a_per_m,
                    args.kd_a_s_per_m,
                    step_s,
                    args.rate_lowpass_hz,
                    limit,
                    ki_factor * args.ki_y_a_per_m_s,
                )
                for _, ki_factor, limit in axes
            ]

        pds = new_pds()
        sensors = [s for s, _, _ in axes]
        peak = 0.0

        def reset() -> None:
            # A new run (the daemon restarted): the filters and the integrals start over.
            nonlocal pds
            pds = new_pds()

        def control(frame: rh.SensorFrame) -> list[float]:
            nonlocal peak
            m = frame.sensor_m
            out = []
            for s, pd in zip(sensors, pds):
                x = m[s]
                a = abs(x)
                if a > peak:
                    peak = a
                out.append(pd.step(x))
            return out

        start = time.monotonic()
        try:
            stats = rh.run_controller(client, control, args.timeout, args.steps, reset)
        except KeyboardInterrupt:
            print("pd_controller: interrupted", file=sys.stderr)
            return 130
        except rh.ClientError as e:
            print(f"pd_controller: error: {e}", file=sys.stderr)
            return 1
        wall = time.monotonic() - start
    print(
        f"pd_controller: answered {stats.frames} frames ({stats.gaps} gaps, "
        f"{client.wrong_version} of a wrong version, {client.skipped} skipped behind real time, "
        f"{stats.new_runs} new runs, {stats.in_contact} in touchdown contact) "
        f"in {wall:.2f} s; peak axis-sensor displacement {peak * 1e6:.1f} um; "
        f"final frame {'seen' if stats.final else 'not seen'}; protocol v{rh.PROTOCOL_VERSION}",
        file=sys.stderr,
    )
    if not stats.final and (args.steps is None or stats.frames < args.steps):
        print(f"pd_controller: error: no sensor frame for {args.timeout} s", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
