/* The floor in C: the least a serial-to-UDP bridge does, without Python.
 *
 *   relay PTY PORT
 *
 * The same relay as floor.py's asyncio one, as an event-loop bridge written in C (gpsd,
 * mavlink-router) would be: epoll waits until the pty is readable, one read() takes what is
 * there, one sendto() sends it to 127.0.0.1:PORT. Nothing is decoded. It first sends "ready".
 * Built by navbridge.bench.floor with the machine's C compiler, when it has one.
 */
#include <arpa/inet.h>
#include <fcntl.h>
#include <stdlib.h>
#include <string.h>
#include <sys/epoll.h>
#include <sys/socket.h>
#include <unistd.h>

int main(int argc, char **argv) {
    if (argc != 3)
        return 64;
    int fd = open(argv[1], O_RDWR | O_NOCTTY | O_NONBLOCK);
    int sock = socket(AF_INET, SOCK_DGRAM, 0);
    int ep = epoll_create1(0);
    if (fd < 0 || sock < 0 || ep < 0)
        return 1;
    struct sockaddr_in to;
    memset(&to, 0, sizeof to);
    to.sin_family = AF_INET;
    to.sin_port = htons((unsigned short)atoi(argv[2]));
    to.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    struct epoll_event want = {.events = EPOLLIN, .data.fd = fd};
    if (epoll_ctl(ep, EPOLL_CTL_ADD, fd, &want) < 0)
        return 1;
    sendto(sock, "ready", 5, 0, (struct sockaddr *)&to, sizeof to);
    char buf[4096];
    for (;;) {
        struct epoll_event got;
        if (epoll_wait(ep, &got, 1, -1) < 1)
            continue;
        ssize_t n = read(fd, buf, sizeof buf);
        if (n > 0)
            sendto(sock, buf, (size_t)n, 0, (struct sockaddr *)&to, sizeof to);
    }
}
