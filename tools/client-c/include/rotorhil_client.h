/* rotorhil controller-side C API: the iceoryx2 client of a running rotorhild, and the
 * reference AMB controller (the firmware core rotorhil-ctrl runs), from tools/client-c.
 *
 * Link with target/<profile>/librotorhil_client_c.a and the system libraries
 *   -lgcc_s -lutil -lrt -lpthread -lm -ldl -lc
 * (cargo rustc -p rotorhil-client-c --lib -- --print native-static-libs lists them).
 * examples/firmware.c is a complete firmware.
 *
 * Errors: a function that fails returns its error value (NULL, -1, or NaN outputs) and leaves a
 * message for rotorhil_last_error() on the calling thread. No function aborts or unwinds on bad
 * input; NULL pointers are checked. Objects are not thread-safe: use each from one thread at a
 * time. Units are SI (m, A, s, ns); currents are AMB control currents I_c. */
#ifndef ROTORHIL_CLIENT_H
#define ROTORHIL_CLIENT_H

#include <stddef.h>
#include <stdint.h>

#include "rotorhil_protocol.h"

#ifdef __cplusplus
extern "C" {
#endif

/* A connection to a daemon over iceoryx2 (opaque). */
typedef struct rotorhil_client rotorhil_client;

/* The reference controller, one axis controller per axis of a manifest (opaque). */
typedef struct rotorhil_controller rotorhil_controller;

/* The message of this thread's last failure, "" if nothing has failed yet. Owned by the
 * library; valid until the next failure on the same thread. Successful calls keep it. */
const char* rotorhil_last_error(void);

/* How rotorhil_client_next_frame waits for a frame (see docs/protocol.md, "Waiting"):
 * BLOCK sleeps on the sensor event at once (no CPU, a kernel wake-up per frame); SPIN polls and
 * never blocks (lowest latency, one busy core); HYBRID polls for a spin budget, then blocks
 * (the speed of SPIN while the daemon answers within the budget; the default). */
#define ROTORHIL_WAIT_BLOCK 0
#define ROTORHIL_WAIT_SPIN 1
#define ROTORHIL_WAIT_HYBRID 2

/* Opens (or creates, if the daemon is not up yet) the iceoryx2 services of rig `rig_name`
 * (the rig file's rig.name, "rk4" for the built-in rig) under `iceoryx2_prefix` (the daemon's
 * --iceoryx2-prefix). busy_poll != 0 spins while waiting for frames (ROTORHIL_WAIT_SPIN);
 * busy_poll == 0 waits hybrid with the default budget (200 us). Returns NULL on failure. */
rotorhil_client* rotorhil_client_open(const char* rig_name, const char* iceoryx2_prefix,
                                      int busy_poll);

/* As rotorhil_client_open, waiting by wait_mode (ROTORHIL_WAIT_BLOCK, _SPIN or _HYBRID) with a
 * hybrid spin budget of spin_ns (0: the default, 200 us; at most 1 s; ignored for the other
 * modes). Returns NULL on failure, a bad mode or budget included. */
rotorhil_client* rotorhil_client_open_wait(const char* rig_name, const char* iceoryx2_prefix,
                                           int wait_mode, uint64_t spin_ns);

/* Parses a wait spec, "block", "spin", "hybrid" or "hybrid:<N>us" (the parser of rotorhild
 * --wait and rotorhil-ctrl --wait), into *wait_mode and *spin_ns for
 * rotorhil_client_open_wait. Returns 0 on success, -1 on a bad spec or a NULL argument (the
 * message of rotorhil_last_error() names the spec; the outputs are untouched). */
int rotorhil_wait_parse(const char* spec, int* wait_mode, uint64_t* spin_ns);

/* Waits up to timeout_ns for the run's manifest (the daemon publishes it when it starts; a
 * client that comes later still gets it) and writes it to *out. It says what every channel
 * of the frames is: sensor_count and axis_count, each channel's name (NUL-padded, print with
 * "%.*s", ROTORHIL_NAME_LEN), station, direction, converter scaling, and the links: an axis's
 * position sensor (axes[i].sensor) and a sensor's axis (sensors[j].axis, ROTORHIL_NO_INDEX for
 * none). Read it before the first frame and index the frames' arrays by it; assume no layout.
 * Returns 1 when written, 0 on timeout (*out untouched), -1 on error. */
int rotorhil_client_manifest(rotorhil_client* client, uint64_t timeout_ns,
                             rotorhil_manifest* out);

/* Waits up to timeout_ns for the next sensor frame and writes it to *out. The manifest is read
 * first (within the same timeout) and every frame's manifest_id is checked against it; a frame
 * of another protocol version is an error ("protocol version N, this client speaks 2"). Returns
 * 1 when a frame was written, 0 on timeout (*out is untouched), -1 on error. A frame with ROTORHIL_STATUS_FINAL in status is the daemon's last.
 * Frames with ROTORHIL_STATUS_LOCKSTEP come in order; without it (real time) only the newest
 * queued frame is returned (older ones would be answered too late). A frame whose run_id
 * differs from the previous one starts a new run (the daemon restarted, steps begin at 0):
 * forget what was answered and reset the controller, as examples/firmware.c does. */
int rotorhil_client_next_frame(rotorhil_client* client, uint64_t timeout_ns,
                               rotorhil_sensor_frame* out);

/* Sends the command answering sensor step answers_step (the frame's step): count control
 * currents (A), one per axis of the manifest in its order, stamped with CLOCK_MONOTONIC.
 * Returns 0 on success, -1 on error (count other than the manifest's axis_count included). The
 * daemon checks the values: non-finite or out-of-range currents, or a future or stale step,
 * are rejected there and counted, and it holds the last good command. */
int rotorhil_client_send(rotorhil_client* client, uint64_t answers_step, const double* currents_a,
                         size_t count);

/* Closes a client and frees it. NULL is a no-op. */
void rotorhil_client_close(rotorhil_client* client);

/* The built-in reference controller `name`, "A" or "B" (Table VII) or "B2" (the two-AMB
 * rig's), on every axis of *manifest: one axis controller per axis, fed by that axis's
 * position sensor, the controller's own section for the axis's name if it has one (B2's
 * amb1_x, amb1_y), else its x or y section by the axis's direction, discretised at the
 * manifest's step_ns and clamped to each axis's current_limit_a. Returns NULL on failure: an unknown name, an axis without a sensor,
 * or a step or limit the design refuses. */
rotorhil_controller* rotorhil_controller_builtin(const char* name,
                                                 const rotorhil_manifest* manifest);

/* One sample of every axis: the sensor channels' displacements (m, manifest order: the frame's
 * sensor_m and sensor_count) in, one control-current command (A) per axis out, in
 * out_currents_a (room for capacity, at least the manifest's axis_count). Deterministic: the
 * same inputs give the same bits as rotorhil-ctrl and rotorhild's internal controller. A
 * non-finite input is rejected by the controller (it returns its last command, its state
 * untouched). Returns the number of currents written, or -1 on a NULL argument or too small a
 * capacity (nothing steps; rotorhil_last_error() says why). */
int rotorhil_controller_step(rotorhil_controller* controller, const double* sensors_m,
                             size_t sensor_count, double* out_currents_a, size_t capacity);

/* Frees a controller. NULL is a no-op. */
void rotorhil_controller_free(rotorhil_controller* controller);

#ifdef __cplusplus
}
#endif

#endif
