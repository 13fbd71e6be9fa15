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

#include <stdint.h>

#include "rotorhil_protocol.h"

#ifdef __cplusplus
extern "C" {
#endif

/* A connection to a daemon over iceoryx2 (opaque). */
typedef struct rotorhil_client rotorhil_client;

/* The reference controller, both axes (opaque). */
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

/* Waits up to timeout_ns for the next sensor frame and writes it to *out. Frames of another
 * protocol version are dropped. Returns 1 when a frame was written, 0 on timeout (*out is
 * untouched), -1 on error. A frame with ROTORHIL_STATUS_FINAL in status is the daemon's last.
 * Frames with ROTORHIL_STATUS_LOCKSTEP come in order; without it (real time) only the newest
 * queued frame is returned (older ones would be answered too late). A frame whose run_id
 * differs from the previous one starts a new run (the daemon restarted, steps begin at 0):
 * forget what was answered and reset the controller, as examples/firmware.c does. */
int rotorhil_client_next_frame(rotorhil_client* client, uint64_t timeout_ns,
                               rotorhil_sensor_frame* out);

/* Sends the command answering sensor step answers_step (the frame's step): control currents
 * for x and y (A), stamped with CLOCK_MONOTONIC. Returns 0 on success, -1 on error. The daemon
 * checks the values: non-finite or out-of-range currents, or a future or stale step, are
 * rejected there and counted, and it holds the last good command. */
int rotorhil_client_send(rotorhil_client* client, uint64_t answers_step, double current_x_a,
                         double current_y_a);

/* Closes a client and frees it. NULL is a no-op. */
void rotorhil_client_close(rotorhil_client* client);

/* The built-in reference controller `name`, "A" or "B" (Table VII), discretised at
 * sample_period_s (the rig's step: 50e-6 for the built-in rig) with its commands clamped to
 * +-max_current_a (current limit minus bias: 2.5 for the built-in rig). Returns NULL on
 * failure: an unknown name, or a period or limit the design refuses. */
rotorhil_controller* rotorhil_controller_builtin(const char* name, double sample_period_s,
                                                 double max_current_a);

/* One sample of both axes: AMB sensor displacements (m, the frame's amb_x_m and amb_y_m) in,
 * control-current commands (A) out, in *out_x_a and *out_y_a. Deterministic: the same inputs
 * give the same bits as rotorhil-ctrl and rotorhild's internal controller. A non-finite input
 * is rejected by the controller (it returns its last command, its state untouched). With a
 * NULL argument nothing steps: NaN is written to the outputs that are not NULL and
 * rotorhil_last_error() names the NULL argument. */
void rotorhil_controller_step(rotorhil_controller* controller, double x_m, double y_m,
                              double* out_x_a, double* out_y_a);

/* Frees a controller. NULL is a no-op. */
void rotorhil_controller_free(rotorhil_controller* controller);

#ifdef __cplusplus
}
#endif

#endif
