/* A controller firmware that speaks raw SocketCAN (CAN protocol 2), with no rotorhil library at
 * all: it reads the daemon's HELLO_MANIFEST (id 0x1FE: the manifest id and the sensor and axis
 * counts), answers the HELLO that follows (0x1FF) with a HELLO_REPLY (0x2FF, the same run id),
 * reads the CAN FD sensor frames of each step (ids 0x110 + p, as many parts as the counts need:
 * one for 4 sensors and 2 axes, two for 6 and 4; config/rotorhil.dbc, `rotorhil dbc --rig FILE`)
 * and, once the step's last part came, answers with the CAN FD command frame (id 0x210) of every
 * axis. The control law is a plain PD of axis i on sensor i (both built-in rigs list their AMB
 * sensors first, in their axes' order: rotorhil describe shows it) with a one-step difference,
 * which is enough to levitate them (it is not Table VII's controller, so its run differs from
 * controller B's). It takes rigs whose axes' sensors are in the first part and whose command
 * fits one frame (axes <= sensors, axes <= 7); others are refused with a message.
 *
 *   cc -O2 -o raw_socketcan raw_socketcan.c && ./raw_socketcan vcan0 [TIMEOUT_S]
 *
 * It gives up when no sensor frame comes for TIMEOUT_S seconds (default 30).
 */
#include <stdlib.h>
#include <linux/can.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <unistd.h>

#define ID_SENSOR_FD 0x110
#define ID_COMMAND_FD 0x210
#define ID_HELLO_MANIFEST 0x1FE
#define ID_HELLO 0x1FF
#define ID_HELLO_REPLY 0x2FF
#define PROTOCOL_VERSION 2
#define STATUS_FINAL 4

static double f64_at(const uint8_t *d, int at) { double v; memcpy(&v, d + at, 8); return v; }
static uint32_t u32_at(const uint8_t *d, int at) { uint32_t v; memcpy(&v, d + at, 4); return v; }
static uint16_t u16_at(const uint8_t *d, int at) { uint16_t v; memcpy(&v, d + at, 2); return v; }

int main(int argc, char **argv) {
    const char *iface = argc > 1 ? argv[1] : "vcan0";
    int s = socket(PF_CAN, SOCK_RAW, CAN_RAW);
    if (s < 0) { perror("socket"); return 1; }
    int on = 1;
    if (setsockopt(s, SOL_CAN_RAW, CAN_RAW_FD_FRAMES, &on, sizeof on) < 0) { perror("CAN_RAW_FD_FRAMES"); return 1; }
    /* 0x110-0x113: the FD sensor parts; 0x1FE-0x1FF: HELLO_MANIFEST and HELLO. */
    struct can_filter filter[2] = { { .can_id = ID_SENSOR_FD, .can_mask = 0x7FC },
                                    { .can_id = ID_HELLO_MANIFEST, .can_mask = 0x7FE } };
    setsockopt(s, SOL_CAN_RAW, CAN_RAW_FILTER, filter, sizeof filter);
    long timeout_s = argc > 2 ? strtol(argv[2], NULL, 10) : 30;
    if (timeout_s <= 0) { fprintf(stderr, "raw_socketcan.c: TIMEOUT_S must be a positive number of seconds\n"); return 1; }
    struct timeval tv = { .tv_sec = timeout_s, .tv_usec = 0 };
    setsockopt(s, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
    struct ifreq ifr;
    memset(&ifr, 0, sizeof ifr);
    strncpy(ifr.ifr_name, iface, IFNAMSIZ - 1);
    if (ioctl(s, SIOCGIFINDEX, &ifr) < 0) { perror(iface); return 1; }
    struct sockaddr_can addr = { .can_family = AF_CAN, .can_ifindex = ifr.ifr_ifindex };
    if (bind(s, (struct sockaddr *)&addr, sizeof addr) < 0) { perror("bind"); return 1; }
    /* Either may start first: the daemon repeats its HELLO until this answers it. */
    fprintf(stderr, "raw_socketcan.c: ready on %s\n", iface);

    /* PD in SI: 8800 A/m and 20 A·s/m (controller B's gains without its filters). */
    const double kp = 8800.0, kd = 20.0, dt = 50e-6, limit = 2.5;
    double last[8] = { 0 }, x[8] = { 0 };
    int sensors = -1, axes = -1;
    /* The step whose first part came, and how many of its parts have come (-1: none). */
    uint32_t step = 0;
    int parts_seen = -1;
    long answered = 0;
    for (;;) {
        struct canfd_frame f;
        ssize_t n = read(s, &f, sizeof f);
        if (n < 0) { fprintf(stderr, "raw_socketcan.c: no sensor frame for %ld s\n", timeout_s); return 1; }
        canid_t id = f.can_id & CAN_SFF_MASK;
        if ((id == ID_HELLO || id == ID_HELLO_MANIFEST) && f.len == 8 && f.data[0] != PROTOCOL_VERSION) {
            fprintf(stderr, "raw_socketcan.c: the daemon speaks CAN protocol version %u, this firmware speaks %d\n", f.data[0], PROTOCOL_VERSION);
            return 1;
        }
        if (id == ID_HELLO_MANIFEST && f.len == 8) {
            sensors = f.data[1];
            axes = f.data[2];
            if (axes < 1 || axes > sensors || axes > 7) {
                fprintf(stderr, "raw_socketcan.c: manifest %08x has %d sensors and %d axes; this example drives axis i from sensor i, all in the first FD part, with one command frame (1 <= axes <= sensors, axes <= 7)\n", u32_at(f.data, 4), sensors, axes);
                return 1;
            }
            continue;
        }
        if (id == ID_HELLO && f.len == 8 && axes >= 0) {
            /* The start handshake: echo the run id (bytes 4-7) in a classic frame. */
            struct can_frame r;
            memset(&r, 0, sizeof r);
            r.can_id = ID_HELLO_REPLY;
            r.can_dlc = 8;
            r.data[0] = PROTOCOL_VERSION;
            memcpy(r.data + 4, f.data + 4, 4);
            if (write(s, &r, CAN_MTU) != CAN_MTU) { perror("write"); return 1; }
            continue;
        }
        if (n != CANFD_MTU || f.len < 64 || axes < 0) continue;
        /* Part p of a step of `parts` (byte 7): p = id - 0x110. */
        int p = (int)id - ID_SENSOR_FD, parts = f.data[7];
        if (p < 0 || p >= parts || f.data[6] != PROTOCOL_VERSION) continue;
        if (u16_at(f.data, 4) & STATUS_FINAL) break;
        if (p == 0) {
            /* A new step: its first part holds the axes' sensors (values 0 .. axes-1). */
            step = u32_at(f.data, 0);
            for (int i = 0; i < axes; i++) x[i] = f64_at(f.data, 8 + 8 * i);
            parts_seen = 1;
        } else if (parts_seen == p && u32_at(f.data, 0) == step) {
            parts_seen++;
        } else {
            /* A part of another step, or one out of order: a torn step, not answered. */
            parts_seen = -1;
            continue;
        }
        if (parts_seen != parts) continue;
        parts_seen = -1;
        struct canfd_frame c;
        memset(&c, 0, sizeof c);
        c.can_id = ID_COMMAND_FD;
        /* 8 header bytes and 8 per axis, rounded up to a CAN FD length. */
        int need = 8 + 8 * axes;
        c.len = need <= 8 ? 8 : need <= 12 ? 12 : need <= 16 ? 16 : need <= 20 ? 20 : need <= 24 ? 24 : need <= 32 ? 32 : need <= 48 ? 48 : 64;
        c.flags = CANFD_BRS;
        memcpy(c.data, &step, 4);
        c.data[4] = PROTOCOL_VERSION;
        c.data[5] = (uint8_t)axes;
        for (int i = 0; i < axes; i++) {
            double current = -(kp * x[i] + kd * (x[i] - last[i]) / dt);
            last[i] = x[i];
            current = current > limit ? limit : (current < -limit ? -limit : current);
            memcpy(c.data + 8 + 8 * i, &current, 8);
        }
        if (write(s, &c, CANFD_MTU) != CANFD_MTU) { perror("write"); return 1; }
        answered++;
    }
    fprintf(stderr, "raw_socketcan.c: answered %ld frames\n", answered);
    close(s);
    return 0;
}
