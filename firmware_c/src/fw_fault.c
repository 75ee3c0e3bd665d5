/* fw_fault.c - fault supervisor; Python twin: sim/fw_ref/fault.py. */
#include "fw_fault.h"

#include "fw_handover.h"
#include "fw_qmath.h"

fw_status_t fw_fault_init(fw_fault_state_t *s, const fw_fault_cfg_t *c)
{
    int32_t bad;
    s->code = FW_FAULT_NONE;
    s->n_over = 0;
    s->n_dis = 0;
    s->n_lock = 0;
    s->since = 0;
    s->events = 0;
    s->n_rest = 0;
    s->n_wrong = 0;
    if (c->enabled != 0 && c->enabled != 1) {
        return FW_ERR_FAULT;
    }
    bad = c->w_max <= 0 || c->w_excess <= 0 || c->n_over < 1 || c->n_lock < 1;
    bad = bad || c->lock_gap < 0 || c->lock_gap >= (INT32_C(1) << 30);
    bad = bad || c->dis_trip <= 0 || c->n_dis < 1;
    bad = bad || c->i_rest <= 0 || c->i_rest > (INT32_C(1) << 20) || c->n_rest < 1;
    bad = bad || c->w_wrong <= 0;
    if (c->enabled == 1 && bad) {
        return FW_ERR_FAULT;
    }
    return FW_OK;
}

int32_t fw_fault_step(fw_fault_state_t *s, const fw_fault_cfg_t *c, int64_t w_hat, int64_t w_ref,
                      int32_t events, int64_t e_hfi, int64_t e_emf, int64_t weight)
{
    int64_t w = w_hat < 0 ? -w_hat : w_hat;
    int64_t w_ref_abs = w_ref < 0 ? -w_ref : w_ref;
    int32_t over = w > c->w_max || w > w_ref_abs + c->w_excess;
    int32_t wrong =
        (w_ref > 0 && w_hat < -(int64_t)c->w_wrong) || (w_ref < 0 && w_hat > (int64_t)c->w_wrong);
    int32_t dis = 0;
    int32_t code = FW_FAULT_NONE;
    s->n_over = over ? s->n_over + 1 : 0;
    int32_t right_side = w_ref == 0 || (w_ref > 0 && w_hat >= 0) || (w_ref < 0 && w_hat <= 0);
    s->n_wrong = wrong ? s->n_wrong + 1 : (right_side ? 0 : s->n_wrong);
    if (events != s->events) {
        s->n_lock = (s->n_lock > 0 && s->since <= c->lock_gap) ? s->n_lock + 1 : 1;
        s->since = 0;
        s->events = events;
    } else if (s->since <= c->lock_gap) {
        s->since = s->since + 1;
    }
    if (weight > 0 && weight < FW_HANDOVER_ONE) {
        int64_t d = e_hfi - fw_rshift_round(e_emf * (FW_HANDOVER_ONE - weight), 15);
        dis = (d < 0 ? -d : d) > c->dis_trip;
    }
    s->n_dis = dis ? s->n_dis + 1 : 0;
    if (s->n_over >= c->n_over) {
        code = FW_FAULT_OVERSPEED;
    } else if (s->n_lock >= c->n_lock) {
        code = FW_FAULT_LOCK_UNRECOVERED;
    } else if (s->n_dis >= c->n_dis) {
        code = FW_FAULT_DISAGREE;
    } else if (s->n_wrong >= c->n_over) {
        code = FW_FAULT_WRONG_WAY;
    }
    if (code != FW_FAULT_NONE) {
        fw_fault_latch(s, code);
    }
    return code;
}

void fw_fault_latch(fw_fault_state_t *s, int32_t code)
{
    s->code = code;
    s->n_rest = 0;
}

void fw_fault_rest(fw_fault_state_t *s, const fw_fault_cfg_t *c, int32_t i_al, int32_t i_be)
{
    int64_t i2 = (int64_t)i_al * i_al + (int64_t)i_be * i_be;
    int64_t lim = c->i_rest;
    if (i2 < lim * lim) {
        s->n_rest = s->n_rest < c->n_rest ? s->n_rest + 1 : c->n_rest;
    } else {
        s->n_rest = 0;
    }
}

int32_t fw_fault_restart_ok(const fw_fault_state_t *s, const fw_fault_cfg_t *c)
{
    return (s->code != FW_FAULT_NONE && s->n_rest >= c->n_rest) ? 1 : 0;
}
