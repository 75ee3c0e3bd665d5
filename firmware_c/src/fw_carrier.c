/* fw_carrier.c - carrier phase accumulator; Python twin: sim/fw_ref/carrier.py. */
#include "fw_carrier.h"

fw_status_t fw_carrier_init(fw_carrier_state_t *s, const fw_carrier_cfg_t *c)
{
    s->phase = 0;
    if (c->inc == 0u || c->inc >= 0x80000000u) {
        return FW_ERR_CARRIER;
    }
    return FW_OK;
}

uint32_t fw_carrier_step(fw_carrier_state_t *s, const fw_carrier_cfg_t *c)
{
    uint32_t ph = s->phase;
    s->phase = ph + c->inc;
    return ph;
}
