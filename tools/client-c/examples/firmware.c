/* A controller firmware in C: a built-in reference controller against a running rotorhild over
 * iceoryx2, the same loop as rotorhil-ctrl. The manifest first, then every sensor frame in, one
 * command out, tagged with the step it answers. Every axis the manifest lists is driven from its
 * own position sensor: no channel layout is assumed, so the same firmware runs any rig.
 *
 *   firmware [ICEORYX2_PREFIX [WAIT [RIG [CONTROLLER]]]]
 *
 * ICEORYX2_PREFIX defaults to "rotorhil" (the daemon's default); WAIT is how to wait for a
 * frame, block, spin, hybrid or hybrid:<N>us (default hybrid: spin 200 us, then block on the
 * sensor event; see docs/protocol.md, "Waiting"); RIG is the rig's name (default "rk4"; the
 * two-AMB rig is "rk4-two-amb"); CONTROLLER a built-in controller, A, B (default) or B2 (the
 * two-AMB rig's), each axis from its own section.
 *
 * Build (from tools/client-c, after cargo build -p rotorhil-client-c):
 *   cc -O2 -I../../plugins/protocol/include -Iinclude examples/firmware.c \
 *      ../../target/debug/librotorhil_client_c.a -lgcc_s -lutil -lrt -lpthread -lm -ldl -lc \
 *      -o firmware
 *
 * Exit code 0 when the daemon's final frame came, 1 on an error or after 10 s without a
 * frame. */
#include <inttypes.h>
#include <stdio.h>

#include "rotorhil_client.h"

#define TIMEOUT_NS 10000000000ull

int main(int argc, char** argv) {
    const char* prefix = argc > 1 ? argv[1] : "rotorhil";
    const char* wait = argc > 2 ? argv[2] : "hybrid";
    const char* rig = argc > 3 ? argv[3] : "rk4";
    const char* controller_name = argc > 4 ? argv[4] : "B";
    int wait_mode = 0;
    uint64_t spin_ns = 0;
    if (rotorhil_wait_parse(wait, &wait_mode, &spin_ns) != 0) {
        fprintf(stderr, "firmware.c: error: %s\n", rotorhil_last_error());
        return 1;
    }
    rotorhil_client* client = rotorhil_client_open_wait(rig, prefix, wait_mode, spin_ns);
    if (client == NULL) {
        fprintf(stderr, "firmware.c: error: %s\n", rotorhil_last_error());
        return 1;
    }
    rotorhil_manifest manifest;
    int got_manifest = rotorhil_client_manifest(client, TIMEOUT_NS, &manifest);
    if (got_manifest != 1) {
        fprintf(stderr, "firmware.c: error: %s\n",
                got_manifest == 0 ? "no manifest for 10 s" : rotorhil_last_error());
        rotorhil_client_close(client);
        return 1;
    }
    fprintf(stderr, "firmware.c: rig %.*s, %u sensors, %u axes:", ROTORHIL_NAME_LEN,
            manifest.rig_name, manifest.sensor_count, manifest.axis_count);
    for (unsigned i = 0; i < manifest.axis_count; i++) {
        const rotorhil_axis_channel* a = &manifest.axes[i];
        if (a->sensor == ROTORHIL_NO_INDEX) {
            fprintf(stderr, "\nfirmware.c: error: axis %u has no position sensor\n", i);
            rotorhil_client_close(client);
            return 1;
        }
        fprintf(stderr, " %.*s (station %u, sensor %.*s)", ROTORHIL_NAME_LEN, a->name,
                a->station, ROTORHIL_NAME_LEN, manifest.sensors[a->sensor].name);
    }
    fprintf(stderr, "\n");
    /* One axis controller per manifest axis, at the manifest's step and current limits. */
    rotorhil_controller* controller = rotorhil_controller_builtin(controller_name, &manifest);
    if (controller == NULL) {
        fprintf(stderr, "firmware.c: error: %s\n", rotorhil_last_error());
        rotorhil_client_close(client);
        return 1;
    }

    int status = 0;
    uint64_t answered = 0;
    uint64_t last_step = 0;
    int seen_any = 0;
    uint32_t run_id = 0; /* the run of the frames answered (0: none seen yet) */
    for (;;) {
        rotorhil_sensor_frame frame;
        int got = rotorhil_client_next_frame(client, TIMEOUT_NS, &frame);
        if (got < 0) {
            fprintf(stderr, "firmware.c: error: %s\n", rotorhil_last_error());
            status = 1;
            break;
        }
        if (got == 0) {
            fprintf(stderr, "firmware.c: error: no sensor frame for 10 s\n");
            status = 1;
            break;
        }
        if (frame.run_id != 0 && frame.run_id != run_id) {
            if (run_id != 0) {
                /* The daemon restarted: its steps begin again, the controller starts over. */
                fprintf(stderr,
                        "firmware.c: a new run (id %08x, was %08x) starts at step %" PRIu64
                        ": the controller's state is reset\n",
                        frame.run_id, run_id, frame.step);
                rotorhil_controller_free(controller);
                controller = rotorhil_controller_builtin(controller_name, &manifest);
                if (controller == NULL) {
                    fprintf(stderr, "firmware.c: error: %s\n", rotorhil_last_error());
                    status = 1;
                    break;
                }
                seen_any = 0;
            }
            run_id = frame.run_id;
        }
        if (frame.status & ROTORHIL_STATUS_FINAL) {
            break;
        }
        /* A frame seen already (or older): the controller steps once per sample. */
        if (seen_any && frame.step <= last_step) {
            continue;
        }
        seen_any = 1;
        last_step = frame.step;

        double currents_a[ROTORHIL_MAX_AXES];
        int axes = rotorhil_controller_step(controller, frame.sensor_m, frame.sensor_count,
                                            currents_a, ROTORHIL_MAX_AXES);
        if (axes < 0 || rotorhil_client_send(client, frame.step, currents_a, (size_t)axes) != 0) {
            fprintf(stderr, "firmware.c: error: %s\n", rotorhil_last_error());
            status = 1;
            break;
        }
        answered++;
    }

    fprintf(stderr, "firmware.c: answered %" PRIu64 " frames\n", answered);
    rotorhil_controller_free(controller);
    rotorhil_client_close(client);
    return status;
}
