/* See posix_port.h. */
#define _DEFAULT_SOURCE /* cfmakeraw, B1000000.. */

#include "posix_port.h"

#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <poll.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

static const struct {
    long baud;
    speed_t speed;
} bauds[] = {
    {9600, B9600},       {19200, B19200},     {38400, B38400},     {57600, B57600},
    {115200, B115200},   {230400, B230400},   {460800, B460800},   {500000, B500000},
    {576000, B576000},   {921600, B921600},   {1000000, B1000000}, {1152000, B1152000},
    {1500000, B1500000}, {2000000, B2000000}, {2500000, B2500000}, {3000000, B3000000},
    {3500000, B3500000}, {4000000, B4000000},
};
#define NBAUDS (sizeof bauds / sizeof bauds[0])

int posix_open_port(const char *prog, const char *path, long baud, int rtscts)
{
    struct termios tio;
    speed_t speed = B0;
    size_t i;
    int fd;
    for (i = 0; i < NBAUDS; i++)
        if (bauds[i].baud == baud)
            speed = bauds[i].speed;
    if (speed == B0) {
        fprintf(stderr, "%s: error: --baud %ld is not a supported rate; rates are:", prog, baud);
        for (i = 0; i < NBAUDS; i++)
            fprintf(stderr, " %ld", bauds[i].baud);
        fprintf(stderr, "\n");
        return -1;
    }
    /* O_NONBLOCK so that open() does not wait for carrier on a modem-control line; blocking
     * again once CLOCAL is set */
    fd = open(path, O_RDWR | O_NOCTTY | O_CLOEXEC | O_NONBLOCK);
    if (fd < 0) {
        fprintf(stderr, "%s: error: cannot open %s: %s\n", prog, path, strerror(errno));
        return -1;
    }
    if (tcgetattr(fd, &tio) != 0) {
        fprintf(stderr, "%s: error: %s is not a tty: %s\n", prog, path, strerror(errno));
        close(fd);
        return -1;
    }
    cfmakeraw(&tio); /* no echo, no CR/LF translation, no XON/XOFF, 8N1 */
    tio.c_cflag |= CLOCAL | CREAD;
    if (rtscts)
        tio.c_cflag |= CRTSCTS;
    else
        tio.c_cflag &= (tcflag_t)~CRTSCTS;
    tio.c_cc[VMIN] = 1;
    tio.c_cc[VTIME] = 0;
    if (cfsetispeed(&tio, speed) != 0 || cfsetospeed(&tio, speed) != 0 ||
        tcsetattr(fd, TCSANOW, &tio) != 0) {
        fprintf(stderr, "%s: error: cannot configure %s at %ld baud: %s\n", prog, path, baud,
                strerror(errno));
        close(fd);
        return -1;
    }
    if (fcntl(fd, F_SETFL, fcntl(fd, F_GETFL) & ~O_NONBLOCK) != 0) {
        fprintf(stderr, "%s: error: %s: %s\n", prog, path, strerror(errno));
        close(fd);
        return -1;
    }
    tcflush(fd, TCIOFLUSH); /* drop what arrived before we were ready, as pyserial does */
    return fd;
}

double posix_now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
}

int posix_fd_arg(const char *prog, const char *flag, const char *text)
{
    char *end;
    long fd;
    errno = 0;
    fd = strtol(text, &end, 10);
    if (errno || *end || end == text || fd < 0 || fd > INT_MAX) {
        fprintf(stderr, "%s: error: %s needs a file descriptor number, got '%s'\n", prog, flag,
                text);
        return -1;
    }
    if (fcntl((int)fd, F_GETFD) < 0) {
        fprintf(stderr, "%s: error: %s %ld: %s\n", prog, flag, fd, strerror(errno));
        return -1;
    }
    return (int)fd;
}

int posix_lifeline_open(const char *prog, const char *text)
{
    return posix_fd_arg(prog, "--lifeline", text);
}

struct pollfd posix_lifeline_pollfd(int fd)
{
    struct pollfd p;
    p.fd = fd; /* a negative fd: poll ignores the entry */
    p.events = POLLIN;
    p.revents = 0;
    return p;
}

int posix_lifeline_cut(const char *prog, const struct pollfd *entry)
{
    if (entry->fd < 0 || entry->revents == 0) /* POLLIN or POLLHUP: end of file */
        return 0;
    fprintf(stderr, "%s: the bench is gone (lifeline closed); exiting\n", prog);
    return 1;
}
