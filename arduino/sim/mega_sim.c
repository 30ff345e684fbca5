/*
 * mega_sim.c - runs the navbot firmware ELF in simavr as an ATmega2560 at
 * 16 MHz, with UART0 on a pty and a DC motor + quadrature encoder model per
 * wheel, so the firmware's PID loop is closed exactly as on the robot.
 *
 *   mega_sim --elf build/navbot.elf [--link PATH] [--fast] [--status-hz N] [faults]
 *
 * Wiring faults, so that `rosrun navbot selftest` can be tested (all off by
 * default; each names the wheel it affects, as the robot's builder would):
 *   --invert-motor left|right    that motor's leads swapped (turns backward)
 *   --swap-encoder-ab left|right that encoder's A and B wires swapped
 *   --swap-encoders              left encoder wired to the right pins and back
 *   --swap-motors                left PWM/DIR drive the right motor and back
 *   --drop-encoder left|right    that encoder gives no edges (unplugged)
 *   --ticks-scale K              encoders give K x TICKS_PER_M per metre
 *
 * stdout: simavr's own "Loaded ..." lines, then exactly one line
 *   READY <pty-slave-path>
 * once the pty (and the --link symlink) exist, then one JSON object per line
 * at --status-hz (sim time; 0 = none):
 *   {"t_s": 1.250, "left": {"pwm": 87, "dir": 1, "speed_mps": 0.3261,
 *    "ticks": 1530, "travel_m": 0.3859}, "right": {...}, "rx_bytes": 512,
 *    "tx_bytes": 2031, "last_rx_t_s": 1.201}
 * pwm 0..255 and dir 0|1 are what the firmware drives on the pins; speed_mps
 * is the model's true wheel speed, forward positive for both wheels (DIR at
 * DIR_FORWARD_LEVEL, config.h, is forward); ticks is the model's encoder
 * count; travel_m the wheel's true travel since start (what a tape measure on
 * the floor would give); left/right are the physical wheels; last_rx_t_s is the sim time the last host byte reached the UART
 * (-1 before any), so a test can time the firmware's watchdog in sim time.
 * Diagnostics go to stderr. SIGINT/SIGTERM stop it cleanly (symlink removed).
 *
 * Pins come from the firmware's own config.h (no second copy), mapped to
 * AVR ports by the Mega 2560 pin table below.
 */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <math.h>
#include <pty.h>
#include <signal.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include <avr_extint.h>
#include <avr_ioport.h>
#include <avr_uart.h>
#include <sim_avr.h>
#include <sim_elf.h>
#include <sim_io.h>
#include <sim_irq.h>
#include <sim_time.h>

#include "config.h"

#define CPU_HZ 16000000UL /* Arduino ELFs carry no frequency: set it */
#define POLL_PERIOD_US 1000 /* pty I/O and the wall-clock throttle */
#define MODEL_PERIOD_US 20  /* motor/encoder step: < 1 tick per step at full speed */
#define THROTTLE_MAX_LAG_NS 100000000LL /* behind wall clock by more: stop catching up */
#define IO_RING_BYTES 8192

/* The plant. Full-duty speeds deliberately differ from the firmware's
 * nominal 1 m/s feed-forward (PID_KF) and from each other, so only a working
 * integrator reaches the commanded speed. */
#define MOTOR_TAU_S 0.10
static const double motor_full_duty_mps[WHEEL_COUNT] = {0.93, 1.06};

/* ---- Mega 2560 pin table (datasheet / variants/mega) ------------------- */
/* Data-space addresses: PINx; DDRx = PINx + 1; PORTx = PINx + 2. */
enum { PIN_B = 0x23, PIN_D = 0x29, PIN_E = 0x2C, PIN_G = 0x32, PIN_H = 0x100 };

typedef struct {
  char port;         /* 'B'.. for AVR_IOCTL_IOPORT_GETIRQ */
  uint16_t pin_reg;  /* PINx address */
  uint8_t bit;
  uint16_t tccr;     /* TCCRnA of the PWM timer, 0 = not a PWM pin */
  uint8_t com_bit;   /* COMnx1 bit in TCCRnA: set while analogWrite drives it */
  uint16_t ocr;      /* OCRnx (low byte; the core runs every timer in 8-bit mode) */
} mega_pin;

static const mega_pin mega_pins[22] = {
    [2] = {'E', PIN_E, 4, 0x90, 5, 0x9A},  [3] = {'E', PIN_E, 5, 0x90, 3, 0x9C},
    [4] = {'G', PIN_G, 5, 0x44, 5, 0x48},  [5] = {'E', PIN_E, 3, 0x90, 7, 0x98},
    [6] = {'H', PIN_H, 3, 0xA0, 7, 0xA8},  [7] = {'H', PIN_H, 4, 0xA0, 5, 0xAA},
    [8] = {'H', PIN_H, 5, 0xA0, 3, 0xAC},  [9] = {'H', PIN_H, 6, 0xB0, 5, 0xB4},
    [10] = {'B', PIN_B, 4, 0xB0, 7, 0xB3}, [11] = {'B', PIN_B, 5, 0x80, 7, 0x88},
    [12] = {'B', PIN_B, 6, 0x80, 5, 0x8A}, [13] = {'B', PIN_B, 7, 0x44, 7, 0x47},
    [18] = {'D', PIN_D, 3, 0, 0, 0},       [19] = {'D', PIN_D, 2, 0, 0, 0},
    [20] = {'D', PIN_D, 1, 0, 0, 0},       [21] = {'D', PIN_D, 0, 0, 0, 0},
};

static const mega_pin* pin_info(int arduino_pin) {
  if (arduino_pin < 0 || arduino_pin >= 22 || !mega_pins[arduino_pin].port) {
    fprintf(stderr, "mega_sim: pin D%d of config.h is not in the simulator's pin table\n",
            arduino_pin);
    exit(2);
  }
  return &mega_pins[arduino_pin];
}

/* ---- State ------------------------------------------------------------- */
typedef struct {
  const mega_pin *pwm, *dir, *enc_a, *enc_b;
  avr_irq_t *irq_a, *irq_b;
  double speed_mps;   /* true wheel speed, forward positive */
  double travel_m;    /* true travel since start */
  double pos_ticks;   /* continuous encoder position */
  long ticks;         /* whole edges generated */
  int level_a, level_b;
  /* Wiring faults (see the header comment). */
  double motor_sign;  /* -1: motor leads swapped */
  int swap_ab;
  int dropped;
} wheel_t;

typedef struct {
  uint8_t buf[IO_RING_BYTES];
  size_t head, len;
} ring_t;

static avr_t* avr;
static wheel_t wheels[WHEEL_COUNT];
static int pty_master = -1, pty_slave = -1;
static char slave_path[PATH_MAX];
static const char* link_path;
static int fast_mode;
static double status_hz = 20.0;
static volatile sig_atomic_t stop_requested;
static ring_t rx_ring, tx_ring; /* host -> AVR, AVR -> host */
static int uart_xoff;
static avr_irq_t* uart_irq;
static unsigned long rx_bytes, tx_bytes, tx_dropped;
static double last_rx_t_s = -1.0;
static struct timespec wall_start;
static avr_cycle_count_t cycle_start;
static avr_cycle_count_t char_cycles;
static double ticks_scale = 1.0;
static int swap_motors, swap_encoders;

static double sim_seconds(void) { return (double)avr->cycle / CPU_HZ; }

static void ring_push(ring_t* r, uint8_t b) {
  if (r->len == sizeof r->buf) return;
  r->buf[(r->head + r->len) % sizeof r->buf] = b;
  r->len++;
}

/* ---- UART <-> pty -------------------------------------------------------- */
static void on_uart_output(struct avr_irq_t* irq, uint32_t value, void* param) {
  (void)irq;
  (void)param;
  tx_bytes++;
  if (tx_ring.len == sizeof tx_ring.buf) {
    tx_dropped++; /* nobody reading the pty: drop rather than stall the AVR */
    return;
  }
  ring_push(&tx_ring, (uint8_t)value);
}

static void on_uart_xon(struct avr_irq_t* irq, uint32_t value, void* param) {
  (void)irq, (void)value, (void)param;
  uart_xoff = 0;
}

static void on_uart_xoff(struct avr_irq_t* irq, uint32_t value, void* param) {
  (void)irq, (void)value, (void)param;
  uart_xoff = 1;
}

/* One byte per character time, as a real 8N1 line delivers them; while the
 * UART's input FIFO is full (XOFF) the byte waits. So does it until the
 * firmware has enabled the receiver (Serial.begin): simavr silently drops
 * bytes before that, and a host that writes right after READY would lose its
 * handshake (on the robot the USB-serial chip's buffer plays this part). */
#define UCSR0B_ADDR 0xC1
#define RXEN0_BIT 4
static avr_cycle_count_t feed_uart(avr_t* a, avr_cycle_count_t when, void* param) {
  (void)a;
  (void)param;
  const int rx_enabled = (avr->data[UCSR0B_ADDR] >> RXEN0_BIT) & 1;
  if (rx_ring.len && !uart_xoff && rx_enabled) {
    const uint8_t b = rx_ring.buf[rx_ring.head];
    rx_ring.head = (rx_ring.head + 1) % sizeof rx_ring.buf;
    rx_ring.len--;
    rx_bytes++;
    last_rx_t_s = sim_seconds();
    avr_raise_irq(uart_irq + UART_IRQ_INPUT, b);
  }
  return when + char_cycles;
}

static void pty_io(void) {
  /* Read only what the ring can take; the rest waits in the kernel. */
  while (rx_ring.len < sizeof rx_ring.buf) {
    uint8_t tmp[512];
    size_t room = sizeof rx_ring.buf - rx_ring.len;
    ssize_t n = read(pty_master, tmp, room < sizeof tmp ? room : sizeof tmp);
    if (n <= 0) break; /* EAGAIN, or EIO while no client has the slave open */
    for (ssize_t i = 0; i < n; i++) ring_push(&rx_ring, tmp[i]);
  }
  while (tx_ring.len) {
    size_t chunk = sizeof tx_ring.buf - tx_ring.head;
    if (chunk > tx_ring.len) chunk = tx_ring.len;
    ssize_t n = write(pty_master, tx_ring.buf + tx_ring.head, chunk);
    if (n <= 0) {
      if (n < 0 && errno != EAGAIN && errno != EINTR) tx_ring.len = 0;
      break;
    }
    tx_ring.head = (tx_ring.head + (size_t)n) % sizeof tx_ring.buf;
    tx_ring.len -= (size_t)n;
  }
  if (!tx_ring.len) tx_ring.head = 0;
}

static int64_t wall_ns_since_start(void) {
  struct timespec now;
  clock_gettime(CLOCK_MONOTONIC, &now);
  return (int64_t)(now.tv_sec - wall_start.tv_sec) * 1000000000LL +
         (now.tv_nsec - wall_start.tv_nsec);
}

static avr_cycle_count_t poll_timer(avr_t* a, avr_cycle_count_t when, void* param) {
  (void)a;
  (void)param;
  pty_io();
  if (!fast_mode) {
    const int64_t sim_ns = (int64_t)((avr->cycle - cycle_start) * 1000000000ULL / CPU_HZ);
    const int64_t ahead_ns = sim_ns - wall_ns_since_start();
    if (ahead_ns > 0) {
      struct timespec ts = {ahead_ns / 1000000000LL, ahead_ns % 1000000000LL};
      nanosleep(&ts, NULL);
    } else if (ahead_ns < -THROTTLE_MAX_LAG_NS) {
      /* The host could not keep up (load): re-base instead of racing later. */
      clock_gettime(CLOCK_MONOTONIC, &wall_start);
      cycle_start = avr->cycle;
    }
  }
  return when + avr_usec_to_cycles(avr, POLL_PERIOD_US);
}

static void skip_sleep(avr_t* a, avr_cycle_count_t how_long) {
  (void)a;
  (void)how_long;
}

/* ---- Motor + encoder model ---------------------------------------------- */
static int read_bit(const mega_pin* p, uint16_t reg_offset) {
  return (avr->data[p->pin_reg + reg_offset] >> p->bit) & 1;
}

/* simavr does not toggle the pins in the core's PWM modes on timers 2/3, so
 * the duty comes from the registers: while COMnx1 is set the pin is the PWM
 * output with duty OCRnx; otherwise (analogWrite 0/255 uses digitalWrite) it
 * is the PORT bit. */
static int read_pwm(const mega_pin* p) {
  if (!read_bit(p, 1)) return 0; /* not an output: the driver sees a pulled-down input */
  if (p->tccr && ((avr->data[p->tccr] >> p->com_bit) & 1)) return avr->data[p->ocr];
  return read_bit(p, 2) ? 255 : 0;
}

static int read_dir(const mega_pin* p) { return read_bit(p, 2); }

/* Quadrature phase for ticks mod 4: forward (ticks rising) is
 * 00 -> 10 -> 11 -> 01 in (A, B), i.e. A leads B, as config.h states. */
static const int phase_a[4] = {0, 1, 1, 0};
static const int phase_b[4] = {0, 0, 1, 1};

static void drive_pin(avr_irq_t* irq, const mega_pin* p, int level) {
  /* Compare with the PIN register, not our last value: the firmware's
   * INPUT_PULLUP makes simavr itself raise the pin to 1. */
  if (read_bit(p, 0) != level) avr_raise_irq(irq, (uint32_t)level);
}

static avr_cycle_count_t model_timer(avr_t* a, avr_cycle_count_t when, void* param) {
  (void)a;
  (void)param;
  const double dt_s = MODEL_PERIOD_US * 1e-6;
  for (int w = 0; w < WHEEL_COUNT; w++) {
    wheel_t* wh = &wheels[w];
    const int duty = read_pwm(wh->pwm);
    const double sign =
        (read_dir(wh->dir) == DIR_FORWARD_LEVEL ? 1.0 : -1.0) * wh->motor_sign;
    const double target = motor_full_duty_mps[w] * duty / PWM_MAX * sign;
    wh->speed_mps += (target - wh->speed_mps) * (dt_s / MOTOR_TAU_S);
    wh->travel_m += wh->speed_mps * dt_s;
    wh->pos_ticks += wh->speed_mps * dt_s * TICKS_PER_M * ticks_scale;
    const long whole = (long)floor(wh->pos_ticks);
    while (wh->ticks != whole) wh->ticks += wh->ticks < whole ? 1 : -1;
    const int phase = (int)(((wh->ticks % 4) + 4) % 4);
    wh->level_a = wh->swap_ab ? phase_b[phase] : phase_a[phase];
    wh->level_b = wh->swap_ab ? phase_a[phase] : phase_b[phase];
    if (wh->dropped) continue; /* the pull-ups hold both pins high */
    drive_pin(wh->irq_a, wh->enc_a, wh->level_a);
    drive_pin(wh->irq_b, wh->enc_b, wh->level_b);
  }
  return when + avr_usec_to_cycles(avr, MODEL_PERIOD_US);
}

/* ---- Status ------------------------------------------------------------- */
static void print_wheel(const char* name, const wheel_t* wh) {
  printf("\"%s\": {\"pwm\": %d, \"dir\": %d, \"speed_mps\": %.4f, \"ticks\": %ld, "
         "\"travel_m\": %.4f}",
         name, read_pwm(wh->pwm), read_dir(wh->dir), wh->speed_mps, wh->ticks, wh->travel_m);
}

static avr_cycle_count_t status_timer(avr_t* a, avr_cycle_count_t when, void* param) {
  (void)a;
  (void)param;
  printf("{\"t_s\": %.4f, ", sim_seconds());
  print_wheel("left", &wheels[WHEEL_LEFT]);
  printf(", ");
  print_wheel("right", &wheels[WHEEL_RIGHT]);
  printf(", \"rx_bytes\": %lu, \"tx_bytes\": %lu, \"last_rx_t_s\": %.4f}\n", rx_bytes, tx_bytes,
         last_rx_t_s);
  fflush(stdout);
  return when + (avr_cycle_count_t)(CPU_HZ / status_hz);
}

/* ---- Setup -------------------------------------------------------------- */
static void stderr_logger(avr_t* a, const int level, const char* format, va_list ap) {
  if (!a || a->log >= level) vfprintf(stderr, format, ap);
}

static void on_signal(int sig) {
  (void)sig;
  stop_requested = 1;
}

static void usage(FILE* out) {
  fprintf(out,
          "usage: mega_sim --elf PATH [--link PATH] [--fast] [--status-hz N]\n"
          "  --elf PATH      firmware ELF (arduino/build/navbot.elf)\n"
          "  --link PATH     also make PATH a symlink to the pty (removed on exit)\n"
          "  --fast          run as fast as possible (default: real time)\n"
          "  --status-hz N   JSON status lines per simulated second (default 20, 0 = off)\n"
          "wiring faults (for testing the self-test):\n"
          "  --invert-motor left|right     --swap-encoder-ab left|right\n"
          "  --swap-encoders               --swap-motors\n"
          "  --drop-encoder left|right     --ticks-scale K (0.1..10)\n");
}

static void open_pty(void) {
  if (openpty(&pty_master, &pty_slave, slave_path, NULL, NULL) != 0) {
    perror("mega_sim: openpty");
    exit(1);
  }
  /* Raw: no echo (it would feed our own output back to the AVR), no CR/LF
   * mangling. The slave stays open here so the master never sees EIO/HUP
   * while hosts come and go. */
  struct termios tio;
  tcgetattr(pty_slave, &tio);
  cfmakeraw(&tio);
  tcsetattr(pty_slave, TCSANOW, &tio);
  fcntl(pty_master, F_SETFL, fcntl(pty_master, F_GETFL) | O_NONBLOCK);
  if (link_path) {
    unlink(link_path); /* a stale link from a killed run */
    if (symlink(slave_path, link_path) != 0) {
      fprintf(stderr, "mega_sim: symlink %s -> %s: %s\n", link_path, slave_path, strerror(errno));
      exit(1);
    }
  }
}

static void remove_link(void) {
  char target[PATH_MAX];
  ssize_t n;
  if (!link_path) return;
  /* Only our own link: a second instance may have taken the name over. */
  n = readlink(link_path, target, sizeof target - 1);
  if (n > 0) {
    target[n] = '\0';
    if (strcmp(target, slave_path) == 0) unlink(link_path);
  }
}

static void setup_wheel(wheel_t* wh, int pwm, int dir, int enc_a, int enc_b) {
  wh->pwm = pin_info(pwm);
  wh->dir = pin_info(dir);
  wh->enc_a = pin_info(enc_a);
  wh->enc_b = pin_info(enc_b);
  wh->irq_a = avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ(wh->enc_a->port), wh->enc_a->bit);
  wh->irq_b = avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ(wh->enc_b->port), wh->enc_b->bit);
  if (!wh->irq_a || !wh->irq_b) {
    fprintf(stderr, "mega_sim: no IRQ for an encoder pin\n");
    exit(1);
  }
  avr_raise_irq(wh->irq_a, 0);
  avr_raise_irq(wh->irq_b, 0);
}

/* "left" | "right" -> wheel index; exits on anything else. */
static int wheel_arg(const char* option, const char* value) {
  if (!strcmp(value, "left")) return WHEEL_LEFT;
  if (!strcmp(value, "right")) return WHEEL_RIGHT;
  fprintf(stderr, "mega_sim: %s wants left or right, got %s\n", option, value);
  exit(2);
}

int main(int argc, char** argv) {
  const char* elf_path = NULL;
  for (int w = 0; w < WHEEL_COUNT; w++) wheels[w].motor_sign = 1.0;
  for (int i = 1; i < argc; i++) {
    if (!strcmp(argv[i], "--elf") && i + 1 < argc) {
      elf_path = argv[++i];
    } else if (!strcmp(argv[i], "--link") && i + 1 < argc) {
      link_path = argv[++i];
    } else if (!strcmp(argv[i], "--fast")) {
      fast_mode = 1;
    } else if (!strcmp(argv[i], "--status-hz") && i + 1 < argc) {
      char* end;
      status_hz = strtod(argv[++i], &end);
      if (*end || status_hz < 0 || status_hz > 10000) {
        fprintf(stderr, "mega_sim: --status-hz wants 0..10000, got %s\n", argv[i]);
        return 2;
      }
    } else if (!strcmp(argv[i], "--invert-motor") && i + 1 < argc) {
      wheels[wheel_arg(argv[i], argv[i + 1])].motor_sign = -1.0;
      i++;
    } else if (!strcmp(argv[i], "--swap-encoder-ab") && i + 1 < argc) {
      wheels[wheel_arg(argv[i], argv[i + 1])].swap_ab = 1;
      i++;
    } else if (!strcmp(argv[i], "--drop-encoder") && i + 1 < argc) {
      wheels[wheel_arg(argv[i], argv[i + 1])].dropped = 1;
      i++;
    } else if (!strcmp(argv[i], "--swap-encoders")) {
      swap_encoders = 1;
    } else if (!strcmp(argv[i], "--swap-motors")) {
      swap_motors = 1;
    } else if (!strcmp(argv[i], "--ticks-scale") && i + 1 < argc) {
      char* end;
      ticks_scale = strtod(argv[++i], &end);
      if (*end || !(ticks_scale >= 0.1 && ticks_scale <= 10.0)) {
        fprintf(stderr, "mega_sim: --ticks-scale wants 0.1..10, got %s\n", argv[i]);
        return 2;
      }
    } else if (!strcmp(argv[i], "--help") || !strcmp(argv[i], "-h")) {
      usage(stdout);
      return 0;
    } else {
      fprintf(stderr, "mega_sim: unknown or incomplete option %s\n", argv[i]);
      usage(stderr);
      return 2;
    }
  }
  if (!elf_path) {
    usage(stderr);
    return 2;
  }

  elf_firmware_t fw;
  memset(&fw, 0, sizeof fw);
  if (elf_read_firmware(elf_path, &fw) != 0) {
    fprintf(stderr, "mega_sim: cannot read firmware %s\n", elf_path);
    return 1;
  }
  avr = avr_make_mcu_by_name("atmega2560");
  if (!avr) {
    fprintf(stderr, "mega_sim: simavr has no atmega2560\n");
    return 1;
  }
  avr_init(avr);
  avr->frequency = CPU_HZ;
  /* simavr's own sleep callback usleeps through each idle spell of the firmware: poll_timer
   * throttles to the wall clock already, and --fast must not be throttled at all. */
  avr->sleep = skip_sleep;
  fw.frequency = CPU_HZ;
  avr_load_firmware(avr, &fw);
  fflush(stdout);
  /* From here on stdout carries only READY and JSON; simavr talks on stderr. */
  avr_global_logger_set(stderr_logger);

  /* simavr 1.6 re-checks level-triggered external interrupts every cycle
   * while the pin is low (D3, the right PWM, is INT5): 5x slower. */
  for (int i = 0; i < 8; i++) avr_extint_set_strict_lvl_trig(avr, i, 0);

  uint32_t flags = 0;
  avr_ioctl(avr, AVR_IOCTL_UART_GET_FLAGS('0'), &flags);
  flags &= ~(AVR_UART_FLAG_STDIO | AVR_UART_FLAG_POLL_SLEEP);
  avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
  uart_irq = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), 0);
  avr_irq_register_notify(uart_irq + UART_IRQ_OUTPUT, on_uart_output, NULL);
  avr_irq_register_notify(uart_irq + UART_IRQ_OUT_XON, on_uart_xon, NULL);
  avr_irq_register_notify(uart_irq + UART_IRQ_OUT_XOFF, on_uart_xoff, NULL);

  /* wheels[] are the physical wheels; a swap fault wires one to the other's pins. */
  setup_wheel(&wheels[WHEEL_LEFT], swap_motors ? PIN_RIGHT_PWM : PIN_LEFT_PWM,
              swap_motors ? PIN_RIGHT_DIR : PIN_LEFT_DIR,
              swap_encoders ? PIN_RIGHT_ENC_A : PIN_LEFT_ENC_A,
              swap_encoders ? PIN_RIGHT_ENC_B : PIN_LEFT_ENC_B);
  setup_wheel(&wheels[WHEEL_RIGHT], swap_motors ? PIN_LEFT_PWM : PIN_RIGHT_PWM,
              swap_motors ? PIN_LEFT_DIR : PIN_RIGHT_DIR,
              swap_encoders ? PIN_LEFT_ENC_A : PIN_RIGHT_ENC_A,
              swap_encoders ? PIN_LEFT_ENC_B : PIN_RIGHT_ENC_B);

  struct sigaction sa;
  memset(&sa, 0, sizeof sa);
  sa.sa_handler = on_signal;
  sigaction(SIGINT, &sa, NULL);
  sigaction(SIGTERM, &sa, NULL);
  signal(SIGPIPE, SIG_IGN);

  open_pty();

  char_cycles = (avr_cycle_count_t)(CPU_HZ * 10 / SERIAL_BAUD); /* 8N1 = 10 bits */
  avr_cycle_timer_register(avr, char_cycles, feed_uart, NULL);
  avr_cycle_timer_register_usec(avr, POLL_PERIOD_US, poll_timer, NULL);
  avr_cycle_timer_register_usec(avr, MODEL_PERIOD_US, model_timer, NULL);
  if (status_hz > 0) {
    avr_cycle_timer_register(avr, (avr_cycle_count_t)(CPU_HZ / status_hz), status_timer, NULL);
  }

  printf("READY %s\n", slave_path);
  fflush(stdout);
  clock_gettime(CLOCK_MONOTONIC, &wall_start);
  cycle_start = avr->cycle;

  int state = cpu_Running;
  while (!stop_requested && state != cpu_Done && state != cpu_Crashed) state = avr_run(avr);

  remove_link();
  if (state == cpu_Crashed) {
    fprintf(stderr, "mega_sim: the firmware crashed at %.3f s\n", sim_seconds());
    return 1;
  }
  if (tx_dropped) fprintf(stderr, "mega_sim: dropped %lu output bytes\n", tx_dropped);
  return 0;
}
