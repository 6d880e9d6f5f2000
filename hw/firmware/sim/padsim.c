/*
 * padsim: runs the pad firmware in simavr with its UART bridged to a pseudo-terminal,
 * paced to real time, and reports every servo pulse it sees on the pins.
 *
 *   padsim FIRMWARE.elf [--speed X]
 *
 * stdout, one line each (other lines, e.g. simavr's own, may appear: ignore them):
 *   @@pty /dev/pts/N                       the host side of the UART (open it at any baud)
 *   @@rx CYCLE N                           N host bytes handed to the UART at CYCLE
 *   @@pulse CH RISE_CYCLE WIDTH_CYCLES     a completed high pulse on servo channel CH
 *                                          (0 pitch A D9, 1 roll A D10, 2 pitch B D5,
 *                                          3 roll B D6); cycles of the 16 MHz clock.
 *                                          Channels 2 and 3 are timed from their pin
 *                                          edges; channels 0 and 1 (hardware PWM) from
 *                                          OCR1A/OCR1B at the frame start (see on_pin)
 * It exits when its stdin reaches end of file (the test that started it is gone) or the
 * firmware crashes. --speed scales simulated time to wall time (1 = real time, the
 * default, so host timeouts mean what they mean on the bench; 0 = as fast as possible).
 */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <pty.h>
#include <signal.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/prctl.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include "avr_ioport.h"
#include "avr_uart.h"
#include "sim_avr.h"
#include "sim_elf.h"
#include "sim_time.h"

#define FREQUENCY 16000000
#define IO_PERIOD_CYCLES 4000 /* poll the pty every 250 us of simulated time */

static avr_t *avr;
static int master = -1;
static uint8_t host_in[4096]; /* host -> AVR bytes not yet accepted by the UART */
static size_t host_in_len, host_in_done;
static uint8_t host_out[4096]; /* AVR -> host bytes not yet written to the pty */
static size_t host_out_len;
static int xon;
static avr_irq_t *uart_input;
static avr_cycle_count_t rise[4];
static int high[4];

static void feed_uart(void) {
    size_t before = host_in_done;
    while (xon && host_in_done < host_in_len) avr_raise_irq(uart_input, host_in[host_in_done++]);
    if (host_in_done > before)
        printf("@@rx %llu %zu\n", (unsigned long long)avr->cycle, host_in_done - before);
    if (host_in_done == host_in_len) host_in_done = host_in_len = 0;
}

static void on_xon(struct avr_irq_t *irq, uint32_t value, void *param) {
    (void)irq; (void)value; (void)param;
    xon = 1;
    feed_uart();
}

static void on_xoff(struct avr_irq_t *irq, uint32_t value, void *param) {
    (void)irq; (void)value; (void)param;
    xon = 0;
}

static void on_uart_byte(struct avr_irq_t *irq, uint32_t value, void *param) {
    (void)irq; (void)param;
    if (host_out_len < sizeof host_out) host_out[host_out_len++] = (uint8_t)value;
}

/* ATmega328P data-space addresses of OCR1A and OCR1B (low byte; high byte follows). */
static const uint16_t ocr_addr[2] = {0x88, 0x8A};

static void on_pin(struct avr_irq_t *irq, uint32_t value, void *param) {
    (void)irq;
    int ch = (int)(intptr_t)param;
    int level = value ? 1 : 0;
    if (ch < 2) {
        /* Hardware PWM (OC1A/OC1B). simavr 1.6 raises the pin at each frame start but
         * keeps timing the compare from the OCR1x value the timer was configured with,
         * so the falling edge it produces is stale. The chip latches OCR1x at BOTTOM
         * (fast PWM mode 14) and holds the pin high for OCR1x + 1 ticks of clk/8: report
         * that width from the register at the rising edge. */
        if (level && !high[ch]) {
            uint16_t ocr = (uint16_t)(avr->data[ocr_addr[ch]] | (avr->data[ocr_addr[ch] + 1] << 8));
            printf("@@pulse %d %llu %llu\n", ch, (unsigned long long)avr->cycle,
                   (unsigned long long)(ocr + 1) * 8);
        }
        high[ch] = level;
        return;
    }
    if (level && !high[ch]) {
        rise[ch] = avr->cycle;
    } else if (!level && high[ch] && rise[ch]) {
        printf("@@pulse %d %llu %llu\n", ch, (unsigned long long)rise[ch],
               (unsigned long long)(avr->cycle - rise[ch]));
    }
    high[ch] = level;
}

/* simavr's own sleep callback usleep()s for every sleep of the firmware (each 100 us
 * tick), which on a busy machine runs the simulation slower than real time; the main
 * loop paces instead, against the wall clock. */
static void no_sleep(struct avr_t *a, avr_cycle_count_t how_long) {
    (void)a; (void)how_long;
}

static void pump_pty(void) {
    if (host_out_len) {
        ssize_t w = write(master, host_out, host_out_len);
        if (w > 0) {
            memmove(host_out, host_out + w, host_out_len - (size_t)w);
            host_out_len -= (size_t)w;
        }
    }
    if (host_in_len < sizeof host_in) {
        ssize_t r = read(master, host_in + host_in_len, sizeof host_in - host_in_len);
        if (r > 0) host_in_len += (size_t)r;
    }
    feed_uart();
}

static uint64_t wall_ns(const struct timespec *t0) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (uint64_t)(t.tv_sec - t0->tv_sec) * 1000000000ull + (uint64_t)t.tv_nsec -
           (uint64_t)t0->tv_nsec;
}

int main(int argc, char **argv) {
    if (argc < 2) {
        fprintf(stderr, "usage: %s FIRMWARE.elf [--speed X]\n", argv[0]);
        return 2;
    }
    double speed = 1.0;
    for (int i = 2; i + 1 < argc; i++)
        if (!strcmp(argv[i], "--speed")) speed = atof(argv[i + 1]);
    prctl(PR_SET_PDEATHSIG, SIGTERM);
    setvbuf(stdout, NULL, _IOLBF, 0);

    elf_firmware_t firmware;
    memset(&firmware, 0, sizeof firmware);
    if (elf_read_firmware(argv[1], &firmware) != 0) {
        fprintf(stderr, "padsim: cannot read %s\n", argv[1]);
        return 1;
    }
    avr = avr_make_mcu_by_name("atmega328p");
    if (!avr) return 1;
    avr_init(avr);
    avr->log = LOG_NONE;
    avr->frequency = FREQUENCY;
    avr_load_firmware(avr, &firmware);
    avr->sleep = no_sleep;

    int slave;
    char name[128];
    if (openpty(&master, &slave, name, NULL, NULL) < 0) {
        fprintf(stderr, "padsim: openpty: %s\n", strerror(errno));
        return 1;
    }
    struct termios tio;
    tcgetattr(master, &tio);
    cfmakeraw(&tio);
    tcsetattr(master, TCSANOW, &tio);
    tcgetattr(slave, &tio);
    cfmakeraw(&tio);
    tcsetattr(slave, TCSANOW, &tio);
    fcntl(master, F_SETFL, fcntl(master, F_GETFL) | O_NONBLOCK);
    /* slave stays open here, so the host may close and reopen it without a hangup */

    uint32_t flags = 0;
    avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
    uart_input = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT),
                            on_uart_byte, NULL);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XON),
                            on_xon, NULL);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XOFF),
                            on_xoff, NULL);
    const struct { char port; int pin; } pins[4] = {{'B', 1}, {'B', 2}, {'D', 5}, {'D', 6}};
    for (int ch = 0; ch < 4; ch++)
        avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ(pins[ch].port),
                                              pins[ch].pin),
                                on_pin, (void *)(intptr_t)ch);

    printf("@@pty %s\n", name);
    fcntl(STDIN_FILENO, F_SETFL, fcntl(STDIN_FILENO, F_GETFL) | O_NONBLOCK);

    struct timespec t0;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    avr_cycle_count_t next_io = 0;
    for (;;) {
        int state = avr_run(avr);
        if (state == cpu_Done || state == cpu_Crashed) {
            fprintf(stderr, "padsim: firmware stopped (state %d)\n", state);
            return 1;
        }
        if (avr->cycle < next_io) continue;
        next_io = avr->cycle + IO_PERIOD_CYCLES;
        pump_pty();
        char c;
        ssize_t r = read(STDIN_FILENO, &c, 1);
        if (r == 0) return 0; /* parent closed our stdin */
        if (speed > 0) {
            uint64_t sim = (uint64_t)(avr_cycles_to_nsec(avr, avr->cycle) / speed);
            uint64_t wall = wall_ns(&t0);
            if (sim > wall + 200000) {
                uint64_t d = sim - wall;
                struct timespec ts = {(time_t)(d / 1000000000ull), (long)(d % 1000000000ull)};
                nanosleep(&ts, NULL);
            }
        }
    }
}
