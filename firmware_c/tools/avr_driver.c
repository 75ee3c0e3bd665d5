/*
 * avr_driver.c - the controller and the actor on an emulated 16-bit-int target: an AVR
 * (atmega1284, int and pointers 16 bits, no struct padding) in simavr. verify/avr.py writes
 * avr_data.h (the runs, their cfgs and inputs as const tables in flash), builds this file with
 * the firmware by avr-gcc, runs the image in simavr and reads the lines it prints.
 *
 * Output: lines on the simavr console register (GPIOR0; simavr prints each as "O:<line>"),
 * every value as the hex of its bytes in memory order (little-endian, this target's layout):
 *   Z <sizeof state> <sizeof cfg> <sizeof in> <sizeof out>   (4 hex digits each, first)
 *   I <int16 status> <state>     after fw_ctrl_init of a run (controller mode)
 *   T <state> <out>              after each fw_ctrl_step
 *   A <int32 out[n_out]>         after each fw_mlp_step (actor mode)
 *   E                            the end; the driver then sleeps with interrupts off, which
 *                                stops simavr
 *
 * Controller mode (AVR_MODE_CTRL): per run r, fw_ctrl_init(cfg r) is printed; if the run has a
 * start state (bytes of fw_ctrl_state_t in this target's layout) it replaces the initialized
 * one; then the run's ticks. Actor mode (AVR_MODE_MLP): AVR_MLP_N inputs, the 2^n_in corners
 * of the int16 box first (bit j of the index: input j at INT16_MAX, else INT16_MIN), then
 * from xorshift32 (seed AVR_MLP_SEED; x ^= x << 13, x ^= x >> 17, x ^= x << 5, one draw per
 * input entry): even records the low 16 bits - 32768 (the whole int16 range), odd records
 * in_lo + ((draw >> 16) (in_hi - in_lo + 1) >> 16) (inside the model's input box).
 */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/pgmspace.h>
#include <avr/sleep.h>
#include <stdint.h>
#include <string.h>

#include "fw_ctrl.h"
#include "fw_mlp.h"

#include "avr_data.h"

#ifdef AVR_ACTOR
extern const fw_mlp_model_t AVR_ACTOR; /* the generated <prefix>_model (a -D define) */
#endif

/* simavr's .mmcu section (its avr_mcu_section.h format: tag, length, value): the core, the
 * clock, and the console register; linked outside the flash (verify/avr.py LDFLAGS), so the
 * image's .data follows .text as simavr's ELF loader expects. */
#define AVR_MCU_NAME "atmega1284"
struct avr_mmcu_name {
    uint8_t tag;
    uint8_t len;
    char name[64];
} __attribute__((__packed__));
struct avr_mmcu_long {
    uint8_t tag;
    uint8_t len;
    uint32_t val;
} __attribute__((__packed__));
struct avr_mmcu_addr {
    uint8_t tag;
    uint8_t len;
    void *what;
} __attribute__((__packed__));
const struct avr_mmcu_name avr_mmcu_name
    __attribute__((section(".mmcu"), used)) = {1, 64, AVR_MCU_NAME};
const struct avr_mmcu_long avr_mmcu_freq
    __attribute__((section(".mmcu"), used)) = {2, 4, 16000000ul};
const struct avr_mmcu_addr avr_mmcu_console
    __attribute__((section(".mmcu"), used)) = {11, sizeof(void *), (void *)&GPIOR0};

static void avr_putc(char c)
{
    GPIOR0 = (uint8_t)c;
}

static void avr_hex(const void *p, size_t n)
{
    static const char digits[] = "0123456789abcdef";
    const uint8_t *b = (const uint8_t *)p;
    size_t k;
    for (k = 0; k < n; k++) {
        avr_putc(digits[b[k] >> 4]);
        avr_putc(digits[b[k] & 15u]);
    }
}

static void avr_hex16(uint16_t v)
{
    uint8_t be[2];
    be[0] = (uint8_t)(v >> 8);
    be[1] = (uint8_t)v;
    avr_hex(be, 2);
}

static void avr_end_line(void)
{
    avr_putc('\r');
}

#ifdef AVR_MODE_CTRL
static void avr_ctrl(void)
{
    static fw_ctrl_state_t st;
    static fw_ctrl_cfg_t cfg;
    fw_ctrl_in_t in;
    fw_ctrl_out_t out;
    uint16_t r;
    uint16_t k;
    uint16_t tick = 0;
    for (r = 0; r < AVR_N_RUNS; r++) {
        const fw_mlp_model_t *actor = NULL;
        int16_t status;
        uint16_t n = pgm_read_word(&avr_n_ticks[r]);
        memcpy_P(&cfg, &avr_cfg[r], sizeof cfg);
#ifdef AVR_ACTOR
        if (pgm_read_byte(&avr_use_actor[r]) != 0u) {
            actor = &AVR_ACTOR;
        }
#endif
        status = (int16_t)fw_ctrl_init(&st, &cfg, actor);
        avr_putc('I');
        avr_hex(&status, sizeof status);
        avr_hex(&st, sizeof st);
        avr_end_line();
        if (pgm_read_byte(&avr_has_start[r]) != 0u) {
            memcpy_P(&st, &avr_start[r], sizeof st);
        }
        for (k = 0; k < n; k++, tick++) {
            memcpy_P(&in, &avr_in[tick], sizeof in);
            fw_ctrl_step(&st, &cfg, actor, &in, &out);
            avr_putc('T');
            avr_hex(&st, sizeof st);
            avr_hex(&out, sizeof out);
            avr_end_line();
        }
    }
}
#endif

#ifdef AVR_MODE_MLP
static uint32_t avr_rng = AVR_MLP_SEED;

static uint32_t avr_draw(void)
{
    avr_rng ^= avr_rng << 13;
    avr_rng ^= avr_rng >> 17;
    avr_rng ^= avr_rng << 5;
    return avr_rng;
}

static void avr_mlp(void)
{
    static int16_t scratch[FW_MLP_SCRATCH_LEN(AVR_MLP_WIDEST)];
    int16_t x[AVR_MLP_N_IN];
    int32_t y[AVR_MLP_N_OUT];
    const fw_mlp_model_t *m = &AVR_ACTOR;
    uint32_t corners = UINT32_C(1) << AVR_MLP_N_IN;
    uint32_t k;
    uint16_t j;
    for (k = 0; k < AVR_MLP_N; k++) {
        for (j = 0; j < AVR_MLP_N_IN; j++) {
            if (k < corners) {
                x[j] = ((k >> j) & 1u) != 0u ? INT16_MAX : INT16_MIN;
            } else if ((k & 1u) == 0u) {
                x[j] = (int16_t)((int32_t)(avr_draw() & 0xFFFFu) - INT32_C(32768));
            } else {
                uint32_t span = (uint32_t)((int32_t)m->in_hi[j] - (int32_t)m->in_lo[j] + 1);
                uint32_t u = (avr_draw() >> 16) * span >> 16; /* 0 .. span - 1 */
                x[j] = (int16_t)((int32_t)m->in_lo[j] + (int32_t)u);
            }
        }
        fw_mlp_step(m, x, scratch, y);
        avr_putc('A');
        avr_hex(y, sizeof y);
        avr_end_line();
    }
}
#endif

int main(void)
{
    avr_putc('Z');
    avr_hex16((uint16_t)sizeof(fw_ctrl_state_t));
    avr_hex16((uint16_t)sizeof(fw_ctrl_cfg_t));
    avr_hex16((uint16_t)sizeof(fw_ctrl_in_t));
    avr_hex16((uint16_t)sizeof(fw_ctrl_out_t));
    avr_end_line();
#ifdef AVR_MODE_CTRL
    avr_ctrl();
#endif
#ifdef AVR_MODE_MLP
    avr_mlp();
#endif
    avr_putc('E');
    avr_end_line();
    cli();
    sleep_cpu();
    return 0;
}
