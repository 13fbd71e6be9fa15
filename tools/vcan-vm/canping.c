/* Opens two raw CAN sockets on an interface, sends a frame on one, receives it on the other. */
#include <linux/can.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <poll.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <unistd.h>

static int open_bound(const char *ifname) {
    int s = socket(PF_CAN, SOCK_RAW, CAN_RAW);
    if (s < 0) { perror("socket(PF_CAN, SOCK_RAW, CAN_RAW)"); exit(1); }
    struct ifreq ifr; memset(&ifr, 0, sizeof ifr);
    strncpy(ifr.ifr_name, ifname, IFNAMSIZ - 1);
    if (ioctl(s, SIOCGIFINDEX, &ifr) < 0) { perror("SIOCGIFINDEX"); exit(1); }
    struct sockaddr_can addr; memset(&addr, 0, sizeof addr);
    addr.can_family = AF_CAN; addr.can_ifindex = ifr.ifr_ifindex;
    if (bind(s, (struct sockaddr *)&addr, sizeof addr) < 0) { perror("bind"); exit(1); }
    return s;
}

int main(int argc, char **argv) {
    const char *ifname = argc > 1 ? argv[1] : (getenv("ROTORHIL_VCAN") ? getenv("ROTORHIL_VCAN") : "vcan0");
    int tx = open_bound(ifname), rx = open_bound(ifname);
    struct can_frame f; memset(&f, 0, sizeof f);
    f.can_id = 0x123; f.can_dlc = 8;
    memcpy(f.data, "\xde\xad\xbe\xef\x01\x02\x03\x04", 8);
    if (write(tx, &f, sizeof f) != sizeof f) { perror("write"); return 1; }
    struct pollfd p = { .fd = rx, .events = POLLIN };
    if (poll(&p, 1, 2000) != 1) { fprintf(stderr, "FAIL: no frame received within 2 s\n"); return 1; }
    struct can_frame g;
    if (read(rx, &g, sizeof g) != sizeof g) { perror("read"); return 1; }
    if (g.can_id != f.can_id || g.can_dlc != f.can_dlc || memcmp(g.data, f.data, 8) != 0) {
        fprintf(stderr, "FAIL: frame differs (id %x dlc %d)\n", g.can_id, g.can_dlc); return 1;
    }
    printf("PASS: sent and received id=0x%03X dlc=%d data=deadbeef01020304 on %s\n", g.can_id, g.can_dlc, ifname);
    return 0;
}
