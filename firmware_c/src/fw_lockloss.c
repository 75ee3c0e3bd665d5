/* fw_lockloss.c - lock-loss detector; Python twin: sim/fw_ref/lockloss.py. */
#include "fw_lockloss.h"

#include "fw_handover.h"
#include "fw_qmath.h"

fw_status_t fw_lockloss_init(fw_lockloss_state_t *s, const fw_lockloss_cfg_t *c)
{
    s->n_pol = 0;
    s->n_tl = 0;
    s->n_e = 0;
    s->n_emf = 0;
    s->holdoff = 0;
    s->events = 0;
    s->last = FW_LOCK_NONE;
    if (c->enabled != 0 && c->enabled != 1) {
        return FW_ERR_LOCK;
    }
    if (c->enabled == 1 && (c->tl_trip <= 0 || c->e_trip <= 0 || c->n_trip < 1)) {
        return FW_ERR_LOCK;
    }
    if (c->enabled == 1 && (c->emf_trip <= 0 || c->w_slow < 0 || c->n_holdoff < 0)) {
        return FW_ERR_LOCK;
    }
    if (c->enabled == 1 && (c->v_pol <= 0 || c->r_marg < 0)) {
        return FW_ERR_LOCK;
    }
    if (c->enabled == 1 && (c->roll_age < 0 || c->roll_age > 1000)) {
        return FW_ERR_LOCK;
    }
    return FW_OK;
}

static int64_t fw_lockloss_abs(int64_t x)
{
    return x < 0 ? -x : x;
}

int32_t fw_lockloss_emf_action(int64_t weight)
{
    return weight >= FW_HANDOVER_ONE ? FW_LOCK_RESEED : FW_LOCK_PIN;
}

int32_t fw_lockloss_step(fw_lockloss_state_t *s, const fw_lockloss_cfg_t *c, int64_t e_abs,
                         int64_t tl, int64_t w_hat, int64_t emf_diff, int64_t weight, int64_t e_q,
                         int64_t v_emf, int64_t i_q, int64_t trusted)
{
    int64_t v = fw_lockloss_abs(v_emf);
    int64_t marg = (v >> 1) + fw_rshift_round(fw_lockloss_abs(i_q) * c->r_marg, 16);
    int64_t e_fwd = v_emf >= 0 ? e_q : -e_q;
    int32_t act = FW_LOCK_NONE;
    if (c->enabled == 0) {
        return FW_LOCK_NONE;
    }
    if (s->holdoff > 0) {
        s->holdoff = s->holdoff - 1;
        return FW_LOCK_NONE;
    }
    s->n_pol = (v > c->v_pol && e_fwd < -marg) ? s->n_pol + 1 : 0;
    s->n_tl = (fw_lockloss_abs(tl) > c->tl_trip) ? s->n_tl + 1 : 0;
    s->n_e = (e_abs > c->e_trip && weight < FW_HANDOVER_ONE / 2) ? s->n_e + 1 : 0;
    s->n_emf = (weight > 0 && fw_lockloss_abs(emf_diff) > c->emf_trip) ? s->n_emf + 1 : 0;
    if (s->n_emf >= c->n_trip) {
        act = fw_lockloss_emf_action(weight);
    } else if (s->n_pol >= c->n_trip || s->n_tl >= c->n_trip) {
        act = (weight < FW_HANDOVER_ONE) ? FW_LOCK_FLIP : FW_LOCK_RESEED;
    } else if (s->n_e >= c->n_trip && trusted != 0) {
        act = FW_LOCK_ROLLBACK;
    } else if (s->n_e >= c->n_trip) {
        act = (fw_lockloss_abs(w_hat) < c->w_slow) ? FW_LOCK_REACQUIRE : FW_LOCK_RESEED;
    }
    if (act != FW_LOCK_NONE) {
        s->events = s->events + 1;
        s->last = act;
        s->holdoff = c->n_holdoff;
        s->n_pol = 0;
        s->n_tl = 0;
        s->n_e = 0;
        s->n_emf = 0;
    }
    return act;
}
