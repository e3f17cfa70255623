/* firmware/sil/harness.c -- software-in-the-loop harness: runs the real firmware ELF on libsimavr.
 *
 * Built as a shared library (make -C firmware sil) and driven from Python by ctypes
 * (src/echinus/hw/sil.py); the instruction loop stays in C. What it does:
 *   - UART0 (host) and UART1 (IMU) input: bytes queued by sil_write() are fed to the chip one per
 *     byte time (10 bits at the given baud) from a cycle timer, respecting the UART's XOFF;
 *   - UART output: every byte the firmware sends is kept until sil_read() drains it;
 *   - legs: sil_legs() reads each leg's PWM duty and direction back from the registers of the pin
 *     table (src/pins.h, the one table the firmware also uses): duty = (OCR + 1) / (TOP + 1) while the
 *     channel's COM bits are 10 (non-inverting fast PWM), else the pin's PORT level (simavr 1.6 does not
 *     toggle pins in every PWM mode, so registers are the reliable source); sign = direction pin;
 *   - markers: every write to GPIOR0 is logged with its cycle count (the firmware brackets each
 *     control update with writes), so cycles per update are counted exactly by the simulator.
 * Speed (../shared/notes/firmware-sil.md): avr->sleep replaced by a no-op, external-interrupt
 * strict level triggering off, UART STDIO/POLL_SLEEP flags cleared.
 */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <avr_extint.h>
#include <avr_uart.h>
#include <sim_avr.h>
#include <sim_cycle_timers.h>
#include <sim_elf.h>
#include <sim_io.h>
#include <sim_irq.h>

#include "pins.h"

#define QCAP (1u << 16) /* bytes, power of two */
#define MCAP (1u << 16) /* marker log entries, power of two */

struct sil;

typedef struct {
  struct sil *s;
  int idx;
  uint8_t in[QCAP];
  uint32_t in_h, in_t;
  uint8_t out[QCAP];
  uint32_t out_h, out_t;
  uint64_t out_dropped;
  int xoff, timer_on;
  avr_cycle_count_t byte_cycles;
  avr_irq_t *irq_in;
} sil_uart_t;

typedef struct sil {
  avr_t *avr;
  sil_uart_t u[2];
  uint64_t m_cycle[MCAP];
  uint8_t m_value[MCAP];
  uint32_t m_h, m_t;
} sil_t;

static void no_sleep(avr_t *avr, avr_cycle_count_t howlong) {
  (void)avr;
  (void)howlong;
}

static avr_cycle_count_t feed_timer(avr_t *avr, avr_cycle_count_t when, void *param) {
  sil_uart_t *u = (sil_uart_t *)param;
  (void)avr;
  if (u->in_h == u->in_t) {
    u->timer_on = 0;
    return 0;
  }
  if (!u->xoff) {
    uint8_t b = u->in[u->in_t];
    u->in_t = (u->in_t + 1) & (QCAP - 1);
    avr_raise_irq(u->irq_in, b);
  }
  return when + u->byte_cycles;
}

static void on_output(avr_irq_t *irq, uint32_t value, void *param) {
  sil_uart_t *u = (sil_uart_t *)param;
  (void)irq;
  uint32_t h = (u->out_h + 1) & (QCAP - 1);
  if (h == u->out_t) {
    ++u->out_dropped;
    return;
  }
  u->out[u->out_h] = (uint8_t)value;
  u->out_h = h;
}

static void on_xon(avr_irq_t *irq, uint32_t value, void *param) {
  (void)irq;
  (void)value;
  ((sil_uart_t *)param)->xoff = 0;
}

static void on_xoff(avr_irq_t *irq, uint32_t value, void *param) {
  (void)irq;
  (void)value;
  ((sil_uart_t *)param)->xoff = 1;
}

static void on_marker(avr_t *avr, avr_io_addr_t addr, uint8_t v, void *param) {
  sil_t *s = (sil_t *)param;
  avr->data[addr] = v;
  uint32_t h = (s->m_h + 1) & (MCAP - 1);
  if (h == s->m_t) s->m_t = (s->m_t + 1) & (MCAP - 1); /* keep the newest */
  s->m_cycle[s->m_h] = avr->cycle;
  s->m_value[s->m_h] = v;
  s->m_h = h;
}

/* Opens the ELF on a fresh simulated chip. baud0/baud1: line rates of UART0/1 [bit/s] for input pacing.
 * Returns NULL (and prints why) on failure. */
sil_t *sil_open(const char *elf, const char *mcu, uint32_t frequency, uint32_t baud0, uint32_t baud1) {
  elf_firmware_t f;
  memset(&f, 0, sizeof(f));
  if (elf_read_firmware(elf, &f) != 0) {
    fprintf(stderr, "sil: cannot read %s\n", elf);
    return NULL;
  }
  avr_t *avr = avr_make_mcu_by_name(mcu);
  if (!avr) {
    fprintf(stderr, "sil: unknown mcu %s\n", mcu);
    return NULL;
  }
  sil_t *s = (sil_t *)calloc(1, sizeof(sil_t));
  if (!s) return NULL;
  s->avr = avr;
  avr_init(avr);
  avr->log = LOG_NONE; /* quiet while loading ("Loaded N .text ...") */
  f.frequency = frequency;
  avr_load_firmware(avr, &f);
  avr->log = LOG_ERROR;
  avr->frequency = frequency;
  avr->sleep = no_sleep;
  for (int i = 0; i < 8; ++i) avr_extint_set_strict_lvl_trig(avr, (uint8_t)i, 0);
  uint32_t bauds[2] = {baud0, baud1};
  for (int i = 0; i < 2; ++i) {
    sil_uart_t *u = &s->u[i];
    char name = (char)('0' + i);
    uint32_t flags = 0;
    u->s = s;
    u->idx = i;
    u->byte_cycles = (avr_cycle_count_t)((10.0 * frequency) / bauds[i] + 0.5);
    avr_ioctl(avr, AVR_IOCTL_UART_GET_FLAGS(name), &flags);
    flags &= ~(uint32_t)(AVR_UART_FLAG_STDIO | AVR_UART_FLAG_POLL_SLEEP);
    avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS(name), &flags);
    u->irq_in = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ(name), UART_IRQ_INPUT);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ(name), UART_IRQ_OUTPUT), on_output, u);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ(name), UART_IRQ_OUT_XON), on_xon, u);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ(name), UART_IRQ_OUT_XOFF), on_xoff, u);
  }
  avr_register_io_write(avr, ECHINUS_MARKER_ADDR, on_marker, s);
  return s;
}

void sil_close(sil_t *s) {
  if (!s) return;
  avr_terminate(s->avr);
  free(s->avr);
  free(s);
}

/* Queues n bytes for UART `uart` (0 or 1); returns the number queued. */
int sil_write(sil_t *s, int uart, const uint8_t *buf, int n) {
  sil_uart_t *u = &s->u[uart & 1];
  int k = 0;
  for (; k < n; ++k) {
    uint32_t h = (u->in_h + 1) & (QCAP - 1);
    if (h == u->in_t) break;
    u->in[u->in_h] = buf[k];
    u->in_h = h;
  }
  if (k && !u->timer_on) {
    u->timer_on = 1;
    avr_cycle_timer_register(s->avr, 1, feed_timer, u);
  }
  return k;
}

/* Bytes still waiting to be fed into UART `uart`. */
int sil_pending(sil_t *s, int uart) {
  sil_uart_t *u = &s->u[uart & 1];
  return (int)((u->in_h - u->in_t) & (QCAP - 1));
}

/* Drops every byte still queued for UART `uart` (e.g. a test unplugging the IMU). */
void sil_flush(sil_t *s, int uart) {
  sil_uart_t *u = &s->u[uart & 1];
  u->in_t = u->in_h;
}

/* Drains up to max bytes the firmware sent on UART `uart`; returns the count. */
int sil_read(sil_t *s, int uart, uint8_t *buf, int max) {
  sil_uart_t *u = &s->u[uart & 1];
  int k = 0;
  while (k < max && u->out_t != u->out_h) {
    buf[k++] = u->out[u->out_t];
    u->out_t = (u->out_t + 1) & (QCAP - 1);
  }
  return k;
}

/* Runs `cycles` more cycles; returns the cpu state (cpu_Done / cpu_Crashed mean the firmware ended). */
int sil_run(sil_t *s, uint64_t cycles) {
  avr_t *avr = s->avr;
  avr_cycle_count_t end = avr->cycle + cycles;
  int state = avr->state;
  while (avr->cycle < end) {
    state = avr_run(avr);
    if (state == cpu_Done || state == cpu_Crashed) break;
  }
  return state;
}

uint64_t sil_cycle(sil_t *s) { return s->avr->cycle; }

uint8_t sil_peek(sil_t *s, uint32_t addr) { return s->avr->data[addr]; }

static double timer_top(avr_t *avr, int timer) {
#define TOP_OF(t, tccra, tccrb, icr) \
  if (timer == t) return (double)(avr->data[icr] | (avr->data[icr + 1] << 8));
  ECHINUS_TIMERS(TOP_OF)
#undef TOP_OF
  return 0.0;
}

static uint32_t tccra_of(int timer) {
#define TCCRA_OF(t, tccra, tccrb, icr) \
  if (timer == t) return tccra;
  ECHINUS_TIMERS(TCCRA_OF)
#undef TCCRA_OF
  return 0;
}

/* Signed duty in [-1, 1] of every leg (ECHINUS_N_LEGS values): + = extend. Returns the leg count. */
int sil_legs(sil_t *s, double *duty) {
  avr_t *avr = s->avr;
#define READ_LEG(leg, pwm, tmr, ch, ocr, dpin, dport, dddr, dbit, pport, pddr, pbit)                     \
  {                                                                                                     \
    uint8_t com = (uint8_t)((avr->data[tccra_of(tmr)] >> (6 - 2 * (ch))) & 3u);                          \
    double d;                                                                                           \
    if (com == 2) {                                                                                     \
      double top = timer_top(avr, tmr);                                                                 \
      double o = (double)(avr->data[ocr] | (avr->data[(ocr) + 1] << 8));                                \
      d = top > 0 ? (o >= top ? 1.0 : (o + 1.0) / (top + 1.0)) : 0.0;                                   \
    } else {                                                                                            \
      d = (avr->data[pport] & (1u << (pbit))) && (avr->data[pddr] & (1u << (pbit))) ? 1.0 : 0.0;        \
    }                                                                                                   \
    duty[leg] = (avr->data[dport] & (1u << (dbit))) ? d : -d;                                          \
  }
  ECHINUS_LEGS(READ_LEG)
#undef READ_LEG
  return ECHINUS_N_LEGS;
}

/* Drains up to max (cycle, value) marker records; returns the count. */
int sil_markers(sil_t *s, uint64_t *cycles, uint8_t *values, int max) {
  int k = 0;
  while (k < max && s->m_t != s->m_h) {
    cycles[k] = s->m_cycle[s->m_t];
    values[k] = s->m_value[s->m_t];
    ++k;
    s->m_t = (s->m_t + 1) & (MCAP - 1);
  }
  return k;
}
