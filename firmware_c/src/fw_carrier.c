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
