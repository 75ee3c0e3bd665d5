/* fw_handover.c - handover weight; Python twin: sim/fw_ref/handover.py. */
#include "fw_handover.h"

#include "fw_qmath.h"

fw_status_t fw_handover_init(const fw_handover_cfg_t *c)
{
    if (c->enabled != 0 && (c->w_lo <= 0 || c->k_ramp <= 0 || c->w_hyst < 0 || c->slew <= 0)) {
        return FW_ERR_HANDOVER;
    }
    if (c->k_iw < 0 || c->w_rise_max < 0) {
        return FW_ERR_HANDOVER;
    }
    if (c->enabled != 0 && c->enabled != 1) {
        return FW_ERR_HANDOVER;
    }
    if (c->fade_hfi != 0 && c->fade_hfi != 1) {
        return FW_ERR_HANDOVER;
    }
    return FW_OK;
}

int64_t fw_handover_ramp(const fw_handover_cfg_t *c, int64_t w_abs)
{
    int64_t r = fw_rshift_round((w_abs - c->w_lo) * c->k_ramp, 16);
    r = r > 0 ? r : 0;
    return r < FW_HANDOVER_ONE ? r : FW_HANDOVER_ONE;
}

int64_t fw_handover_weight(const fw_handover_cfg_t *c, int64_t w_old, int64_t w_hat, int64_t i_q)
{
    int64_t rise = fw_rshift_round((i_q < 0 ? -i_q : i_q) * c->k_iw, 16);
    int64_t w_abs = (w_hat < 0 ? -w_hat : w_hat) - (rise < c->w_rise_max ? rise : c->w_rise_max);
    int64_t lo;
    int64_t hi;
    int64_t w;
    if (c->enabled == 0) {
        return 0;
    }
    w_abs = w_abs > 0 ? w_abs : 0;
    lo = fw_handover_ramp(c, w_abs);
    hi = fw_handover_ramp(c, w_abs + c->w_hyst);
    w = w_old > lo ? w_old : lo;
    w = w < hi ? w : hi;
    w = w > w_old - c->slew ? w : w_old - c->slew;
    return w < w_old + c->slew ? w : w_old + c->slew;
}
