/* rotorhil wire protocol, version 1: the frames of plugins/protocol/src/lib.rs, byte for byte.
 * A test in that crate checks every size and offset defined here against the Rust layout.
 * Units are SI (m, A, rad/s, rad, ns); currents are AMB control currents I_c. */
#ifndef ROTORHIL_PROTOCOL_H
#define ROTORHIL_PROTOCOL_H

#include <stdint.h>

#define ROTORHIL_PROTOCOL_VERSION 1
#define ROTORHIL_STATUS_AMB_ENABLED 1
#define ROTORHIL_STATUS_IN_CONTACT 2
#define ROTORHIL_STATUS_FINAL 4    /* the run's last frame: not a sample, do not answer it */
#define ROTORHIL_STATUS_LOCKSTEP 8 /* the daemon waits: answer every frame in order; else
                                    * (real time) a controller behind skips to the newest */

/* Published by the daemon at every step k (sampled at sim_time_ns = k * step_ns). */
typedef struct rotorhil_sensor_frame {
    uint16_t version;            /* ROTORHIL_PROTOCOL_VERSION */
    uint16_t status;             /* ROTORHIL_STATUS_* bits */
    uint32_t run_id;             /* random, nonzero, new at every daemon start (0: none, CAN);
                                  * the steps restart at 0 with a new run: reset on a change */
    uint64_t step;               /* k */
    uint64_t sim_time_ns;
    uint64_t publish_monotonic_ns; /* daemon CLOCK_MONOTONIC at publish */
    double amb_x_m, amb_y_m;     /* AMB sensor (station 26) */
    double disk_x_m, disk_y_m;   /* disk probes (station 14) */
    int32_t amb_x_code, amb_y_code, disk_x_code, disk_y_code; /* ADC codes */
    double coil_current_x_a, coil_current_y_a;
    double speed_rad_per_s, rotor_angle_rad;
} rotorhil_sensor_frame;

/* Sent by a controller: the command answering sensor step answers_step. */
typedef struct rotorhil_command_frame {
    uint16_t version;            /* ROTORHIL_PROTOCOL_VERSION */
    uint16_t reserved[3];
    uint64_t answers_step;
    uint64_t send_monotonic_ns;  /* controller CLOCK_MONOTONIC at send */
    double current_x_a, current_y_a;
} rotorhil_command_frame;

#define ROTORHIL_SENSOR_FRAME_SIZE 112
#define ROTORHIL_COMMAND_FRAME_SIZE 40
#define ROTORHIL_SENSOR_OFFSET_RUN_ID 4
#define ROTORHIL_SENSOR_OFFSET_STEP 8
#define ROTORHIL_SENSOR_OFFSET_AMB_X_M 32
#define ROTORHIL_SENSOR_OFFSET_AMB_X_CODE 64
#define ROTORHIL_SENSOR_OFFSET_COIL_CURRENT_X_A 80
#define ROTORHIL_SENSOR_OFFSET_ROTOR_ANGLE_RAD 104
#define ROTORHIL_COMMAND_OFFSET_ANSWERS_STEP 8
#define ROTORHIL_COMMAND_OFFSET_CURRENT_X_A 24
#define ROTORHIL_COMMAND_OFFSET_CURRENT_Y_A 32

#endif
