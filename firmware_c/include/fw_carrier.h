/*
 * fw_carrier.h - HF carrier phase accumulator; Python twin: sim/fw_ref/carrier.py.
 * phase (uint32, 2^32 = one carrier period) advances by inc = floor(2^32 f_h T_s + 0.5) per
 * tick (frequency error of the rounding: carrier.frequency_error_hz, 1.1e-6 Hz at 1.2 kHz).
 */
#ifndef FW_CARRIER_H
#define FW_CARRIER_H

#include <stdint.h>

#include "fw_types.h"

/* cffi-begin */
typedef struct {
    uint32_t inc; /* phase increment per tick, binary angle of the carrier period */
} fw_carrier_cfg_t;

typedef struct {
    uint32_t phase; /* carrier phase of the current tick, binary angle */
} fw_carrier_state_t;
/* cffi-end */

/* fw_carrier_step inline (one add a tick: a call would cost more than the step) */
static inline uint32_t fw_carrier_step(fw_carrier_state_t *s, const fw_carrier_cfg_t *c)
{
    uint32_t ph = s->phase;
    s->phase = ph + c->inc;
    return ph;
}

/* cffi-begin */
/** This tick's phase; the accumulator advances by inc (mod 2^32). (Inline, above.) */
uint32_t fw_carrier_step(fw_carrier_state_t *s, const fw_carrier_cfg_t *c);

/** Phase 0; FW_ERR_CARRIER if inc is 0 or >= 2^31 (carrier at or above Nyquist), else FW_OK. */
fw_status_t fw_carrier_init(fw_carrier_state_t *s, const fw_carrier_cfg_t *c);
/* cffi-end */

#endif /* FW_CARRIER_H */
